//! `navrl report DIR`: regenerates a run's (or a folder of runs') tables and plots from the
//! files in its directory alone: return curves (moving average) as PNG, one panel per phase,
//! environment and action space with one curve per train type, and a Markdown table of the
//! runs.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use crate::durable;
use crate::picture::{line_chart, panels};
use crate::store::{moving_average, RunDir};

/// Whether `dir` holds a run, itself or one level below.
pub fn holds_runs(dir: &Path) -> bool {
    runs_under(dir).is_ok()
}

/// Run directories at `dir` itself or one level below it, sorted by name.
fn runs_under(dir: &Path) -> Result<Vec<RunDir>> {
    let own = RunDir {
        path: dir.to_path_buf(),
    };
    if own.state().is_ok() {
        return Ok(vec![own]);
    }
    let mut runs: Vec<PathBuf> = std::fs::read_dir(dir)?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.join("state.json").exists())
        .collect();
    runs.sort();
    if runs.is_empty() {
        bail!(
            "{} holds no navrl run (no state.json here or one level below)",
            dir.display()
        );
    }
    Ok(runs.into_iter().map(|path| RunDir { path }).collect())
}

/// A panel's title and its curves, named by train type.
type Panel = (String, Vec<(String, Vec<(f64, f64)>)>);

/// Panels in order of first appearance.
fn add_curve(groups: &mut Vec<Panel>, title: &str, name: String, curve: Vec<(f64, f64)>) {
    match groups.iter_mut().find(|g| g.0 == title) {
        Some(g) => g.1.push((name, curve)),
        None => groups.push((title.to_string(), vec![(name, curve)])),
    }
}

fn save_panels(groups: &[Panel], what: &str, path: &Path) -> Result<()> {
    let charts: Vec<_> = groups
        .iter()
        .map(|(title, curves)| {
            line_chart(
                &format!("{title}: {what}"),
                "environment steps",
                curves,
                480,
                300,
            )
        })
        .collect();
    panels(&charts, 2)
        .save(path)
        .with_context(|| format!("writing {}", path.display()))
}

pub fn report(dir: &Path, window: usize) -> Result<String> {
    let runs = runs_under(dir)?;
    let mut md = String::new();
    writeln!(md, "| run | phase | train type | envs | steps | episodes | training time (s) | stopped by | final return (MA {window}) | mean safe flight in training (m) | policy |")?;
    writeln!(md, "|---|---|---|---|---:|---:|---:|---|---:|---:|---|")?;
    let mut groups: Vec<Panel> = vec![];
    let mut probe_groups: Vec<Panel> = vec![];
    for run in &runs {
        let s = run.state()?;
        let eps = run.episodes()?;
        let returns: Vec<f32> = eps.iter().map(|e| e.ret).collect();
        let curve: Vec<(f64, f64)> = (0..eps.len())
            .map(|i| {
                (
                    eps[i].step as f64,
                    moving_average(&returns[..=i], window).unwrap_or(0.0) as f64,
                )
            })
            .collect();
        let dist = eps.iter().map(|e| e.distance_m).sum::<f32>() / eps.len().max(1) as f32;
        let name = run
            .path
            .file_name()
            .map_or("run".into(), |n| n.to_string_lossy().to_string());
        writeln!(
            md,
            "| {name} | {} | {} | {} | {} | {} | {:.0} | {} | {} | {dist:.1} | {} |",
            s.phase,
            s.train_type,
            s.envs.join(" "),
            s.step,
            s.episodes,
            s.train_s,
            s.stop_reason,
            moving_average(&returns, window).map_or("-".into(), |r| format!("{r:.2}")),
            s.policy_line()
        )?;
        let variant = run.config().map_or("?", |c| c.actions.variant.name());
        let envs = match s.envs.len() {
            0..=2 => s.envs.join("+"),
            n => format!("{n} envs"),
        };
        let title = format!("{} {envs} {variant}", s.phase);
        add_curve(&mut groups, &title, s.train_type.to_string(), curve);
        let probes: Vec<(f64, f64)> = run
            .probes()?
            .iter()
            .map(|p| (p.step as f64, p.msf_m as f64))
            .collect();
        if !probes.is_empty() {
            add_curve(&mut probe_groups, &title, s.train_type.to_string(), probes);
        }
    }
    save_panels(
        &groups,
        &format!("return (MA {window})"),
        &dir.join("returns.png"),
    )?;
    writeln!(
        md,
        "\nreturns.png: moving-average return against environment steps, one panel per phase, \
         environments and action space ({}), one curve per train type.",
        groups
            .iter()
            .map(|g| g.0.as_str())
            .collect::<Vec<_>>()
            .join("; ")
    )?;
    if !probe_groups.is_empty() {
        save_panels(&probe_groups, "probe flight (m)", &dir.join("probes.png"))?;
        writeln!(
            md,
            "\nprobes.png: mean flight from the validation poses at each probe, one curve per \
             train type; the best probe's weights are the run's policy."
        )?;
    }
    durable::write_file(dir.join("report.md"), &md)?;
    Ok(md)
}
