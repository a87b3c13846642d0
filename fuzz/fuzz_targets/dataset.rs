#![no_main]
//! `navrl::inputs`'s `dataset` target under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Some(t) = navrl::inputs::target("dataset") {
        let _ = (t.run)(data);
    }
});
