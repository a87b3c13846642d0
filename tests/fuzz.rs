//! A short fuzzing budget for every parser of outside input (`navrl::inputs`): seeded random
//! edits of valid inputs, no coverage feedback (that is `fuzz/`, with cargo fuzz). No input
//! may panic, and none may make the parser hold more than `CAP` bytes at once.
//! `NAVRL_FUZZ_CASES` sets the cases per target (2000 by default).

use navrl::inputs::{run_budget, CountingAlloc, TARGETS};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

/// The most one case may hold beyond what was held before it: a world with its textures, the
/// tiny network twice (loading and its init), an input's copies. Inputs here are a few KB.
const CAP: u64 = 256 << 20;

#[test]
fn no_parser_of_outside_input_panics_or_allocates_without_bound() {
    let cases: u64 = std::env::var("NAVRL_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000);
    let mut failures = vec![];
    for t in TARGETS {
        let r = run_budget(t, cases, 0xF022).unwrap();
        eprintln!(
            "{:12} {:6} cases {:6} rejected {:8.0} cases/s peak {:6.1} MB",
            t.name,
            r.cases,
            r.rejected,
            r.cases as f64 / r.seconds.max(1e-9),
            r.peak_bytes as f64 / 1e6
        );
        if let Some((input, msg)) = &r.panic {
            failures.push(format!(
                "{}: panicked ({msg}) on {:?}",
                t.name,
                String::from_utf8_lossy(&input[..input.len().min(400)])
            ));
        }
        if r.peak_bytes > CAP {
            failures.push(format!("{}: one case held {} bytes", t.name, r.peak_bytes));
        }
        assert!(
            r.rejected > 0,
            "{}: no mutated input was ever rejected",
            t.name
        );
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
