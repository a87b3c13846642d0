#![no_main]
//! `navrl::inputs`'s `config` target under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Some(t) = navrl::inputs::target("config") {
        let _ = (t.run)(data);
    }
});
