//! `navrl profile`: the paper's compute-cost table (SPEC section 7) for this machine. Per train
//! type: trainable weights and forward MACs of the trained layers (from the model), runtime of
//! K training iterations, peak memory, and energy where the hardware exposes it — for the
//! paper's path (full forward through frozen layers) and navrl's (cached trunk outputs).
//! Each case runs in a child process so its peak memory (VmHWM) is its own.

use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use crate::config::Config;
use crate::model::{device_for, AlexNetDuel, TrainType};
use crate::rl::Learner;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CaseResult {
    pub train_type: TrainType,
    pub cached: bool,
    pub iterations: usize,
    pub runtime_s: f64,
    pub peak_rss_mb: f64,
    /// Joules per iteration, when RAPL exposes package energy.
    pub energy_j: Option<f64>,
}

fn vm_hwm_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse::<f64>().ok())
        })
        .map_or(0.0, |kb| kb / 1024.0)
}

/// Package energy in microjoules summed over RAPL domains, if readable.
fn rapl_uj() -> Option<u64> {
    let dir = Path::new("/sys/class/powercap");
    let mut total = None;
    for e in std::fs::read_dir(dir).ok()?.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if name.starts_with("intel-rapl:") && name.matches(':').count() == 1 {
            let v: u64 = std::fs::read_to_string(e.path().join("energy_uj"))
                .ok()?
                .trim()
                .parse()
                .ok()?;
            total = Some(total.unwrap_or(0) + v);
        }
    }
    total
}

/// One case in this process: K iterations of a training step on a replay-like batch.
pub fn run_case(
    cfg: &Config,
    tt: TrainType,
    cached: bool,
    iterations: usize,
) -> Result<CaseResult> {
    let spec = cfg.net_spec()?;
    let dev = device_for(cfg.model.backend)?;
    let mut rl = cfg.rl.clone();
    rl.cache_frozen = cached;
    let mut learner = Learner::new(
        AlexNetDuel::init(&spec, cfg.seed, &dev),
        spec.clone(),
        tt,
        &rl,
        &dev,
    )?;
    let b = learner.synthetic_batch(rl.batch, cfg.seed)?;
    for _ in 0..2 {
        learner.train_step(&b)?;
    }
    let e0 = rapl_uj();
    let t = Instant::now();
    for _ in 0..iterations {
        learner.train_step(&b)?;
    }
    let runtime_s = t.elapsed().as_secs_f64();
    let energy_j = match (e0, rapl_uj()) {
        (Some(a), Some(z)) if z >= a => Some((z - a) as f64 / 1e6 / iterations as f64),
        _ => None,
    };
    Ok(CaseResult {
        train_type: tt,
        cached,
        iterations,
        runtime_s,
        peak_rss_mb: vm_hwm_mb(),
        energy_j,
    })
}

/// Runs every case in a child `navrl profile-case` and writes the table (Markdown + CSV) and
/// the normalised bar plot into `out`.
pub fn profile(
    cfg_name: &str,
    overrides: &[String],
    iterations: usize,
    out: &Path,
) -> Result<String> {
    let cfg = Config::load(cfg_name, overrides)?;
    let spec = cfg.net_spec()?;
    let exe = std::env::current_exe().context("locating the navrl binary")?;
    let mut results = vec![];
    for tt in TrainType::PAPER {
        for cached in [false, true] {
            if cached && tt == TrainType::E2e {
                continue;
            }
            let mut cmd = Command::new(&exe);
            cmd.args([
                "profile-case",
                "-c",
                cfg_name,
                "--train-type",
                &tt.to_string(),
                "--iterations",
                &iterations.to_string(),
            ]);
            for o in overrides {
                cmd.args(["--set", o]);
            }
            if cached {
                cmd.arg("--cached");
            }
            tracing::info!(
                "profiling {tt} ({})",
                if cached { "cached" } else { "full forward" }
            );
            let o = cmd.output().context("running navrl profile-case")?;
            if !o.status.success() {
                bail!(
                    "profile-case {tt} failed: {}",
                    String::from_utf8_lossy(&o.stderr)
                );
            }
            results.push(
                serde_json::from_slice::<CaseResult>(&o.stdout)
                    .context("reading profile-case output")?,
            );
        }
    }
    std::fs::create_dir_all(out)?;
    let e2e = results[0].runtime_s;
    let mut md = String::new();
    let mut csv = csv::Writer::from_writer(vec![]);
    csv.write_record([
        "train_type",
        "path",
        "trainable_weights",
        "train_macs",
        "iterations",
        "runtime_s",
        "ms_per_iter",
        "speedup_vs_e2e",
        "peak_rss_mb",
        "energy_j_per_iter",
    ])?;
    writeln!(
        md,
        "# navrl profile: preset {}, {} iterations, batch {}, backend {}\n",
        cfg.preset, iterations, cfg.rl.batch, cfg.model.backend
    )?;
    writeln!(md, "| train type | path | trainable weights | forward MAC (trained) | runtime (s) | ms/iter | vs e2e | peak memory (MB) | energy/iter |")?;
    writeln!(md, "|---|---|---:|---:|---:|---:|---:|---:|---|")?;
    for r in &results {
        let path = if r.cached {
            "cached trunk"
        } else {
            "full forward"
        };
        let (w, m) = (
            spec.trainable_params(r.train_type),
            spec.trainable_macs(r.train_type),
        );
        let energy = r
            .energy_j
            .map_or("not measurable here".to_string(), |j| format!("{j:.3} J"));
        let ms = 1e3 * r.runtime_s / r.iterations as f64;
        writeln!(
            md,
            "| {} | {path} | {w} | {m} | {:.2} | {ms:.2} | {:.1}x | {:.0} | {energy} |",
            r.train_type,
            r.runtime_s,
            e2e / r.runtime_s,
            r.peak_rss_mb
        )?;
        csv.write_record([
            r.train_type.to_string(),
            (if r.cached { "cached" } else { "full" }).into(),
            w.to_string(),
            m.to_string(),
            r.iterations.to_string(),
            format!("{:.4}", r.runtime_s),
            format!("{ms:.3}"),
            format!("{:.2}", e2e / r.runtime_s),
            format!("{:.1}", r.peak_rss_mb),
            r.energy_j.map_or(String::new(), |j| format!("{j:.4}")),
        ])?;
    }
    std::fs::write(out.join("profile.md"), &md)?;
    std::fs::write(out.join("profile.csv"), csv.into_inner()?)?;
    let bars: Vec<(String, f64)> = results
        .iter()
        .map(|r| {
            (
                format!("{}{}", r.train_type, if r.cached { "*" } else { "" }),
                r.runtime_s / e2e,
            )
        })
        .collect();
    crate::picture::bar_chart(
        "training runtime, normalised to e2e (* = cached trunk)",
        &bars,
    )
    .save(out.join("profile.png"))?;
    Ok(md)
}
