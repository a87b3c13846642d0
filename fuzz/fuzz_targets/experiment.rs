#![no_main]
//! `navrl::inputs`'s `experiment` target under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Some(t) = navrl::inputs::target("experiment") {
        let _ = (t.run)(data);
    }
});
