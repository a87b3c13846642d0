#![no_main]
//! `navrl::inputs`'s `checkpoint` target under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Some(t) = navrl::inputs::target("checkpoint") {
        let _ = (t.run)(data);
    }
});
