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

use super::roofline;
use crate::config::Config;
use crate::durable;
use crate::model::{device_of, AlexNetDuel, TrainType};
use crate::rl::{Batch, Learner};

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

/// A freshly initialised learner of train type `tt` (`cached`: on the trunk features stored
/// with the frames) and a replay-like batch for it.
fn case_learner(cfg: &Config, tt: TrainType, cached: bool) -> Result<(Learner, Batch)> {
    let spec = cfg.net_spec()?;
    let dev = device_of(&cfg.model)?;
    let mut rl = cfg.rl.clone();
    rl.cache_frozen = cached;
    let net = AlexNetDuel::init(&spec, cfg.seed, &dev);
    let learner = Learner::new(net, spec, tt, &rl, &dev)?;
    let batch = learner.synthetic_batch(rl.batch, cfg.seed)?;
    Ok((learner, batch))
}

/// One case in this process: K iterations of a training step on a replay-like batch.
pub fn run_case(
    cfg: &Config,
    tt: TrainType,
    cached: bool,
    iterations: usize,
) -> Result<CaseResult> {
    let (mut learner, b) = case_learner(cfg, tt, cached)?;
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

/// The drone's own loop: act on the newest frame (one forward, which also yields the trunk's
/// features to cache), then one training step of the train type (lastK on cached features).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LoopResult {
    pub train_type: TrainType,
    pub iterations: usize,
    /// Loops per second.
    pub hz: f64,
    /// Milliseconds of each loop spent acting.
    pub act_ms: f64,
    /// The threads the kernels ran on.
    pub cores: usize,
    pub peak_rss_mb: f64,
}

/// The on-board loop in this process, `iterations` times after two warm-up loops.
pub fn run_loop(cfg: &Config, tt: TrainType, iterations: usize) -> Result<LoopResult> {
    let (mut learner, b) = case_learner(cfg, tt, tt != TrainType::E2e)?;
    let [h, w] = learner.spec().input;
    let frame: Vec<u8> = (0..3 * h * w).map(|i| (i * 7 % 251) as u8).collect();
    let (mut act, mut total) = (0.0, 0.0);
    for k in 0..iterations + 2 {
        let t = Instant::now();
        learner.evaluate(&[&frame])?;
        let acted = t.elapsed().as_secs_f64();
        learner.train_step(&b)?;
        if k >= 2 {
            act += acted;
            total += t.elapsed().as_secs_f64();
        }
    }
    let n = iterations.max(1) as f64;
    Ok(LoopResult {
        train_type: tt,
        iterations,
        hz: n / total.max(1e-9),
        act_ms: 1e3 * act / n,
        cores: crate::model::kernel_threads(),
        peak_rss_mb: vm_hwm_mb(),
    })
}

/// `navrl profile-case` as a child process; with `pin`, on CPU 0 alone (`taskset`), as a
/// drone's single core would run it.
fn run_child(cfg_name: &str, overrides: &[String], args: &[String], pin: bool) -> Result<Vec<u8>> {
    let exe = std::env::current_exe().context("locating the navrl binary")?;
    let mut cmd = if pin {
        let mut c = Command::new("taskset");
        c.args(["-c", "0"]).arg(&exe);
        c
    } else {
        Command::new(&exe)
    };
    cmd.args(["profile-case", "-c", cfg_name]).args(args);
    for o in overrides {
        cmd.args(["--set", o]);
    }
    let o = cmd.output().context("running navrl profile-case")?;
    if !o.status.success() {
        bail!(
            "profile-case {} failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr)
        );
    }
    Ok(o.stdout)
}

/// Whether `taskset` can pin a process here.
fn can_pin() -> bool {
    Command::new("taskset")
        .args(["-c", "0", "true"])
        .output()
        .is_ok_and(|o| o.status.success())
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
    let mut results = vec![];
    for tt in TrainType::PAPER {
        for cached in [false, true] {
            if cached && tt == TrainType::E2e {
                continue;
            }
            let mut args = vec![
                "--train-type".to_string(),
                tt.to_string(),
                "--iterations".into(),
                iterations.to_string(),
            ];
            if cached {
                args.push("--cached".into());
            }
            tracing::info!(
                "profiling {tt} ({})",
                if cached { "cached" } else { "full forward" }
            );
            let stdout = run_child(cfg_name, overrides, &args, false)?;
            results.push(
                serde_json::from_slice::<CaseResult>(&stdout)
                    .context("reading profile-case output")?,
            );
        }
    }
    std::fs::create_dir_all(out)?;
    let peak = roofline::detect(crate::parallel::cores());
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
        "step_macs",
        "gflops",
        "share_of_peak",
    ])?;
    writeln!(
        md,
        "# navrl profile: preset {}, {} iterations, batch {}, backend {}\n",
        cfg.preset, iterations, cfg.rl.batch, cfg.model.backend
    )?;
    writeln!(md, "Peak: {peak}.\n")?;
    writeln!(md, "| train type | path | trainable weights | forward MAC (trained) | runtime (s) | ms/iter | vs e2e | peak memory (MB) | energy/iter | step MAC | GFLOP/s (of peak) |")?;
    writeln!(md, "|---|---|---:|---:|---:|---:|---:|---:|---|---:|---:|")?;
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
        let macs = step_macs(&spec, r.train_type, r.cached, cfg.rl.batch);
        let gflops = roofline::achieved_gflops(macs, ms / 1e3);
        let of_peak = gflops / peak.gflops(peak.cores);
        writeln!(
            md,
            "| {} | {path} | {w} | {m} | {:.2} | {ms:.2} | {:.1}x | {:.0} | {energy} | {macs} | {gflops:.1} ({:.0} %) |",
            r.train_type,
            r.runtime_s,
            e2e / r.runtime_s,
            r.peak_rss_mb,
            100.0 * of_peak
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
            macs.to_string(),
            format!("{gflops:.2}"),
            format!("{of_peak:.3}"),
        ])?;
    }
    onboard_table(&mut md, cfg_name, overrides, iterations, &spec, &peak)?;
    durable::write_file(out.join("profile.md"), &md)?;
    durable::write_file(out.join("profile.csv"), csv.into_inner()?)?;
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

/// Multiply-adds of one training step: the online network's forward on the batch's frames and
/// Double DQN's two forwards on the next frames (the online net picks, the target net scores),
/// each from the cached trunk where the step has one, and the two gradients (input and
/// weights) of every trained layer.
pub fn step_macs(spec: &crate::model::NetSpec, tt: TrainType, cached: bool, batch: usize) -> u64 {
    let forward = if cached {
        spec.trainable_macs(tt)
    } else {
        spec.total_macs()
    };
    (batch * (3 * forward + 2 * spec.trainable_macs(tt))) as u64
}

/// The on-board loop per train type, on one core (a child pinned by `taskset`, where it can)
/// and on every core, with the acting forward's rate beside the peak.
fn onboard_table(
    md: &mut String,
    cfg_name: &str,
    overrides: &[String],
    iterations: usize,
    spec: &crate::model::NetSpec,
    peak: &roofline::Peak,
) -> Result<()> {
    let pin = can_pin();
    if !pin {
        tracing::warn!("taskset cannot pin here: the on-board loop runs on every core only");
    }
    writeln!(
        md,
        "\nOn-board loop: act on the newest frame ({} MAC), then one training step (lastK on \
         cached trunk features), {iterations} loops; one core is `taskset -c 0`.\n",
        spec.total_macs()
    )?;
    writeln!(
        md,
        "| train type | cores | loop rate (Hz) | act (ms) | act GFLOP/s (of peak) | train step (ms) | peak memory (MB) |"
    )?;
    writeln!(md, "|---|---:|---:|---:|---:|---:|---:|")?;
    for tt in TrainType::PAPER {
        for pinned in [true, false] {
            if pinned && !pin {
                continue;
            }
            tracing::info!(
                "on-board loop {tt} on {}",
                if pinned { "one core" } else { "every core" }
            );
            let args = [
                "--train-type".to_string(),
                tt.to_string(),
                "--iterations".into(),
                iterations.to_string(),
                "--onboard".into(),
            ];
            let stdout = run_child(cfg_name, overrides, &args, pinned)?;
            let r: LoopResult =
                serde_json::from_slice(&stdout).context("reading profile-case --onboard output")?;
            let loop_ms = 1e3 / r.hz;
            let gflops = roofline::achieved_gflops(spec.total_macs() as u64, r.act_ms / 1e3);
            writeln!(
                md,
                "| {tt} | {} | {:.1} | {:.2} | {gflops:.1} ({:.0} %) | {:.2} | {:.0} |",
                r.cores,
                r.hz,
                r.act_ms,
                100.0 * gflops / peak.gflops(r.cores),
                loop_ms - r.act_ms,
                r.peak_rss_mb
            )?;
        }
    }
    Ok(())
}
