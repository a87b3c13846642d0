//! `navrl model`: the network's layers and, per train type, the trainable weights and the
//! forward multiply-accumulates of the trained layers — all computed from the layers.

use std::fmt::Write as _;

use anyhow::Result;

use crate::config::Config;
use crate::model::TrainType;

fn human(n: usize) -> String {
    match n {
        n if n >= 1_000_000_000 => format!("{:.2} G", trunc2(n as f64 / 1e9)),
        n if n >= 1_000_000 => format!("{:.2} M", trunc2(n as f64 / 1e6)),
        n if n >= 1_000 => format!("{:.1} k", (n as f64 / 1e2).floor() / 10.0),
        n => n.to_string(),
    }
}

/// Truncation (not rounding) to two decimals, as the paper's tables do.
fn trunc2(x: f64) -> f64 {
    (x * 100.0).floor() / 100.0
}

fn grouped(n: usize) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

pub fn model_table(cfg: &Config) -> Result<String> {
    let spec = cfg.net_spec()?;
    let mut s = String::new();
    writeln!(
        s,
        "AlexNetDuel, preset {} ({}x{}x3 in, {} actions)\n",
        cfg.preset, spec.input[1], spec.input[0], spec.actions
    )?;
    writeln!(s, "| layer | output | params | forward MAC |")?;
    writeln!(s, "|---|---|---:|---:|")?;
    for r in spec.layers() {
        let (c, h, w) = r.output;
        let out = if h == 1 && w == 1 {
            c.to_string()
        } else {
            format!("{h}x{w}x{c}")
        };
        writeln!(
            s,
            "| {} | {} | {} | {} |",
            r.name,
            out,
            grouped(r.params),
            human(r.macs)
        )?;
    }
    writeln!(
        s,
        "| total | | {} | {} |\n",
        grouped(spec.total_params()),
        human(spec.total_macs())
    )?;
    writeln!(s, "| train type | trainable weights | share | forward MAC of trained layers | cached feature width |")?;
    writeln!(s, "|---|---:|---:|---:|---:|")?;
    let total = spec.total_params() as f64;
    for tt in [
        TrainType::E2e,
        TrainType::Last(5),
        TrainType::Last(4),
        TrainType::Last(3),
        TrainType::Last(2),
        TrainType::Last(1),
    ] {
        let p = spec.trainable_params(tt);
        let feat = spec
            .feature_dim(tt)
            .map_or("-".to_string(), |d| d.to_string());
        writeln!(
            s,
            "| {tt} | {} | {:.1} % | {} | {feat} |",
            grouped(p),
            100.0 * p as f64 / total,
            human(spec.trainable_macs(tt))
        )?;
    }
    Ok(s)
}
