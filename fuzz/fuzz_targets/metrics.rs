#![no_main]
//! `navrl::inputs`'s `metrics` target under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Some(t) = navrl::inputs::target("metrics") {
        let _ = (t.run)(data);
    }
});
