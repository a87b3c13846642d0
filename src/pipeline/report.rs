//! `navrl report DIR`: regenerates a run's (or a folder of runs') tables and plots from the
//! files in its directory alone: return curves (moving average) as PNG, one panel per phase,
//! environment and action space with one curve per train type, and a Markdown table of the
//! runs.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Result};

use super::commands::variant_name;
use super::plot::{line_chart, panels};
use super::run_dir::{moving_average, RunDir};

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

pub fn report(dir: &Path, window: usize) -> Result<String> {
    let runs = runs_under(dir)?;
    let mut md = String::new();
    writeln!(md, "| run | phase | train type | envs | steps | episodes | training time (s) | final return (MA {window}) | mean safe flight in training (m) |")?;
    writeln!(md, "|---|---|---|---|---:|---:|---:|---:|---:|")?;
    // (panel title, curves named by train type), panels in order of first appearance.
    let mut groups: Vec<(String, Vec<(String, Vec<(f64, f64)>)>)> = vec![];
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
            "| {name} | {} | {} | {} | {} | {} | {:.0} | {} | {dist:.1} |",
            s.phase,
            s.train_type,
            s.envs.join(" "),
            s.step,
            s.episodes,
            s.train_s,
            moving_average(&returns, window).map_or("-".into(), |r| format!("{r:.2}"))
        )?;
        let variant = run
            .config()
            .map_or("?", |c| variant_name(c.actions.variant));
        let envs = match s.envs.len() {
            0..=2 => s.envs.join("+"),
            n => format!("{n} envs"),
        };
        let title = format!("{} {envs} {variant}", s.phase);
        let curve = (s.train_type.to_string(), curve);
        match groups.iter_mut().find(|g| g.0 == title) {
            Some(g) => g.1.push(curve),
            None => groups.push((title, vec![curve])),
        }
    }
    let charts: Vec<_> = groups
        .iter()
        .map(|(title, curves)| {
            line_chart(
                &format!("{title}: return (MA {window})"),
                "environment steps",
                curves,
                480,
                300,
            )
        })
        .collect();
    panels(&charts, 2).save(dir.join("returns.png"))?;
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
    std::fs::write(dir.join("report.md"), &md)?;
    Ok(md)
}
