#![no_main]
//! `navrl::inputs`'s `env_file` target under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Some(t) = navrl::inputs::target("env_file") {
        let _ = (t.run)(data);
    }
});
