#![no_main]
//! `navrl::inputs`'s `sdk_reply` target under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Some(t) = navrl::inputs::target("sdk_reply") {
        let _ = (t.run)(data);
    }
});
