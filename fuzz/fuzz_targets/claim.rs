#![no_main]
//! `navrl::inputs`'s `claim` target under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Some(t) = navrl::inputs::target("claim") {
        let _ = (t.run)(data);
    }
});
