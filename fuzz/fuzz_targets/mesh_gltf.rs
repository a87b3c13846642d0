#![no_main]
//! `navrl::inputs`'s `mesh_gltf` target under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Some(t) = navrl::inputs::target("mesh_gltf") {
        let _ = (t.run)(data);
    }
});
