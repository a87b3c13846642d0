#![no_main]
//! `navrl::inputs`'s `state_line` target under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Some(t) = navrl::inputs::target("state_line") {
        let _ = (t.run)(data);
    }
});
