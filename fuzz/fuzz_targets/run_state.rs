#![no_main]
//! `navrl::inputs`'s `run_state` target under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Some(t) = navrl::inputs::target("run_state") {
        let _ = (t.run)(data);
    }
});
