//! Runs every fuzz target of `navrl::inputs` (or those named) on N mutated inputs each and
//! prints cases/s, the inputs rejected, the slowest case and the most memory a case held.
//! A panicking input is written to `fuzz-crash-<target>.bin` and the run fails.
//!
//! `cargo run --release --example fuzz -- [--cases N] [--seed S] [TARGET...]`; with
//! `--write-seeds DIR` it writes each target's seeds to `DIR/<target>/` (cargo fuzz's corpus)
//! instead.

use anyhow::{bail, Context, Result};
use navrl::inputs::{run_budget, target, CountingAlloc, TARGETS};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

fn main() -> Result<()> {
    let mut cases = 10_000u64;
    let mut seed = 1u64;
    let mut names = vec![];
    let mut write_seeds = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--cases" => cases = args.next().context("--cases N")?.parse()?,
            "--seed" => seed = args.next().context("--seed S")?.parse()?,
            "--write-seeds" => write_seeds = Some(args.next().context("--write-seeds DIR")?),
            name => names.push(name.to_string()),
        }
    }
    let chosen: Vec<_> = if names.is_empty() {
        TARGETS.iter().collect()
    } else {
        names
            .iter()
            .map(|n| target(n).with_context(|| format!("no fuzz target {n:?}")))
            .collect::<Result<_>>()?
    };
    if let Some(dir) = write_seeds {
        for t in chosen {
            let d = std::path::Path::new(&dir).join(t.name);
            std::fs::create_dir_all(&d)?;
            for (k, s) in (t.seeds)()?.iter().enumerate() {
                std::fs::write(d.join(format!("seed-{k}")), s)?;
            }
        }
        return Ok(());
    }
    println!(
        "{:12} {:>8} {:>9} {:>10} {:>11} {:>9}  what",
        "target", "cases", "rejected", "cases/s", "slowest ms", "peak MB"
    );
    let mut crashed = vec![];
    for t in chosen {
        let r = run_budget(t, cases, seed)?;
        println!(
            "{:12} {:>8} {:>9} {:>10.0} {:>11.2} {:>9.1}  {}",
            t.name,
            r.cases,
            r.rejected,
            r.cases as f64 / r.seconds.max(1e-9),
            r.slowest_s * 1e3,
            r.peak_bytes as f64 / 1e6,
            t.what
        );
        if let Some((input, msg)) = r.panic {
            let file = format!("fuzz-crash-{}.bin", t.name);
            std::fs::write(&file, &input)?;
            println!("  PANIC: {msg} (input in {file})");
            crashed.push(t.name);
        }
    }
    if !crashed.is_empty() {
        bail!("panics in {}", crashed.join(", "));
    }
    Ok(())
}
