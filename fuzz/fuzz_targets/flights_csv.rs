#![no_main]
//! `navrl::inputs`'s `flights_csv` target under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Some(t) = navrl::inputs::target("flights_csv") {
        let _ = (t.run)(data);
    }
});
