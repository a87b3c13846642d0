//! `navrl experiment`: the paper's matrix — Cloud x {normal, dilated}, Condo x {normal,
//! rotated}, Twisty x normal; train types e2e, last4, last3, last2 and meta-only — run (or
//! resumed, or reused where finished) from one meta run, then the MSF table in the paper's
//! layout (Markdown and CSV), the normalised MSF plot and the return graphs.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{bail, Result};

use super::msf_table::msf_of;
use super::names::{finetune_run, meta_run};
use super::train::{finetune_or_reuse, meta_phase, run_or_reuse};
use crate::config::Config;
use crate::env::ActionVariant;
use crate::model::TrainType;
use crate::picture::grouped_bar_chart;
use crate::sim::Library;

/// The paper's rows.
pub const PAPER_ROWS: [(&str, ActionVariant); 5] = [
    ("cloud", ActionVariant::Normal),
    ("cloud", ActionVariant::Dilated),
    ("condo", ActionVariant::Normal),
    ("condo", ActionVariant::Rotated),
    ("twisty", ActionVariant::Normal),
];

/// Parses "cloud:normal,condo:rotated".
pub fn parse_rows(spec: &str) -> Result<Vec<(String, ActionVariant)>> {
    spec.split(',')
        .map(|r| {
            let (env, v) = r.split_once(':').unwrap_or((r, "normal"));
            if env.is_empty() {
                bail!("empty environment in --rows {spec:?}");
            }
            Ok((env.trim().to_string(), v.trim().parse()?))
        })
        .collect()
}

pub fn experiment(
    cfg: &Config,
    out: &Path,
    rows: &[(String, ActionVariant)],
    resume: bool,
) -> Result<String> {
    let lib = Library::load(&cfg.library.env_dirs)?;
    run_or_reuse(cfg, &meta_run(out), meta_phase(cfg, &lib, resume))?;
    let cols = ["e2e", "last4", "last3", "last2", "meta"];
    let mut md = format!(
        "# navrl experiment: preset {}, Mean Safe Flight (m) over {} fixed starts\n\n",
        cfg.preset, cfg.eval.starts
    );
    writeln!(md, "| environment | action space | {} |", cols.join(" | "))?;
    writeln!(md, "|---|---|{}", "---:|".repeat(cols.len()))?;
    let mut csv = csv::Writer::from_writer(vec![]);
    csv.write_record(["environment", "action_space"].iter().chain(&cols))?;
    let mut bars = vec![];
    for (env, variant) in rows {
        let mut c = cfg.clone();
        c.actions.variant = *variant;
        let v = *variant;
        let mut msf = vec![];
        for tt in TrainType::PAPER {
            finetune_or_reuse(&c, out, env, v, tt, resume)?;
            msf.push(msf_of(&c, Some(&finetune_run(out, env, v, tt)), env, c.eval.starts)?.mean);
        }
        msf.push(msf_of(&c, Some(&meta_run(out)), env, c.eval.starts)?.mean);
        let cells = |digits: usize, sep: &str| {
            msf.iter()
                .map(|m| format!("{m:.digits$}"))
                .collect::<Vec<_>>()
                .join(sep)
        };
        writeln!(md, "| {env} | {v} | {} |", cells(1, " | "))?;
        let fields = [env.clone(), v.to_string()].into_iter();
        csv.write_record(fields.chain(msf.iter().map(|m| format!("{m:.3}"))))?;
        let e2e = msf[0].max(1e-6);
        bars.push((
            format!("{env} {v}"),
            msf.iter().map(|m| (*m / e2e) as f64).collect::<Vec<_>>(),
        ));
    }
    let mean_ratio: Vec<String> = (0..cols.len())
        .map(|c| {
            let r = bars.iter().map(|(_, b)| b[c]).sum::<f64>() / bars.len().max(1) as f64;
            format!("{:.0}%", 100.0 * r)
        })
        .collect();
    writeln!(
        md,
        "| mean of MSF / e2e MSF | | {} |",
        mean_ratio.join(" | ")
    )?;
    writeln!(
        md,
        "\nmsf_normalized.png: MSF / e2e MSF per row, one bar per column ({}).",
        cols.join(", ")
    )?;
    std::fs::write(out.join("msf.md"), &md)?;
    std::fs::write(out.join("msf.csv"), csv.into_inner()?)?;
    grouped_bar_chart("Mean Safe Flight normalised to e2e", &cols, &bars)
        .save(out.join("msf_normalized.png"))?;
    super::report::report(out, cfg.finetune.return_window)?;
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_parse() {
        let r = parse_rows("cloud:dilated,twisty").unwrap();
        assert_eq!(
            r,
            vec![
                ("cloud".to_string(), ActionVariant::Dilated),
                ("twisty".to_string(), ActionVariant::Normal)
            ]
        );
        assert!(parse_rows("cloud:sideways").is_err());
    }
}
