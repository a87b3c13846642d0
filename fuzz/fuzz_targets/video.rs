#![no_main]
//! `navrl::inputs`'s `video` target under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Some(t) = navrl::inputs::target("video") {
        let _ = (t.run)(data);
    }
});
