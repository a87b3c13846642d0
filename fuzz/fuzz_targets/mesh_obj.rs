#![no_main]
//! `navrl::inputs`'s `mesh_obj` target under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Some(t) = navrl::inputs::target("mesh_obj") {
        let _ = (t.run)(data);
    }
});
