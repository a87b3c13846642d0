//! `navrl experiment`: the paper's matrix — Cloud x {normal, dilated}, Condo x {normal,
//! rotated}, Twisty x normal; train types e2e, last4, last3, last2 and meta-only — run (or
//! resumed, or reused where finished) from one meta run per seed, then the MSF table in the
//! paper's layout with 95 % intervals (Markdown and CSV), the ratios to e2e with bootstrap
//! intervals, the normalised MSF plot with them and the return graphs.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{bail, Result};

use super::msf_table::msf_of;
use super::names::{finetune_run, meta_run, seed_roots};
use super::train::{finetune_or_reuse, meta_phase, run_or_reuse};
use crate::config::Config;
use crate::env::ActionVariant;
use crate::eval::stats::{mean_ci95, ratio_ci95, Interval, Paired, PAPER_RATIO};
use crate::eval::MsfResult;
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

/// The matrix for each seed (`seeds` empty: the config's seed, runs directly in `out`; else
/// one folder `out/seed-<s>` per seed, each with its own meta run), then the table over all of
/// them with 95 % intervals.
pub fn experiment(
    cfg: &Config,
    out: &Path,
    rows: &[(String, ActionVariant)],
    seeds: &[u64],
    resume: bool,
) -> Result<String> {
    let lib = Library::load(&cfg.library.env_dirs)?;
    let runs = seed_roots(cfg, out, seeds);
    // msf[row][column][seed]: each seed's MSF result of that cell.
    let mut msf: Vec<Vec<Vec<MsfResult>>> = vec![vec![vec![]; COLS.len()]; rows.len()];
    for (c, dir) in &runs {
        run_or_reuse(c, &meta_run(dir), meta_phase(c, &lib, resume))?;
        for (cells, (env, variant)) in msf.iter_mut().zip(rows) {
            let mut c = c.clone();
            c.actions.variant = *variant;
            let v = *variant;
            for (k, tt) in TrainType::PAPER.into_iter().enumerate() {
                finetune_or_reuse(&c, dir, env, v, tt, resume)?;
                let run = finetune_run(dir, env, v, tt);
                cells[k].push(msf_of(&c, Some(&run), env, c.eval.starts)?);
            }
            cells[COLS.len() - 1].push(msf_of(&c, Some(&meta_run(dir)), env, c.eval.starts)?);
        }
    }
    let table = Table::new(rows, &msf);
    let md = table.markdown(cfg, runs.len());
    std::fs::write(out.join("msf.md"), &md)?;
    std::fs::write(out.join("msf.csv"), table.csv()?)?;
    grouped_bar_chart(
        "Mean Safe Flight normalised to e2e (95 % bootstrap intervals)",
        &COLS,
        &table.normalised(),
        &table.normalised_bounds(),
    )
    .save(out.join("msf_normalized.png"))?;
    for (_, dir) in &runs {
        super::report::report(dir, cfg.finetune.return_window)?;
    }
    Ok(md)
}

const COLS: [&str; 5] = ["e2e", "last4", "last3", "last2", "meta"];
/// Bootstrap resamples for the ratio intervals, and their seed (fixed: the same table twice).
const RESAMPLES: usize = 2000;
const BOOTSTRAP_SEED: u64 = 7;

/// The matrix's figures: per cell the MSF with its interval, per cell and overall the ratio
/// to e2e with its bootstrap interval.
struct Table<'a> {
    rows: &'a [(String, ActionVariant)],
    /// [row][column]: MSF, across seeds (across starts with one seed).
    cells: Vec<Vec<Interval>>,
    /// [row][column]: MSF / e2e MSF.
    ratios: Vec<Vec<Interval>>,
    /// [column]: the mean over rows of MSF / e2e MSF.
    overall: Vec<Interval>,
}

impl<'a> Table<'a> {
    fn new(rows: &'a [(String, ActionVariant)], msf: &[Vec<Vec<MsfResult>>]) -> Self {
        let f64s = |r: &MsfResult| r.distances.iter().map(|&d| d as f64).collect::<Vec<_>>();
        let cells = msf
            .iter()
            .map(|row| {
                row.iter()
                    .map(|seeds| {
                        let mut i = match seeds.as_slice() {
                            [one] => mean_ci95(&f64s(one)),
                            _ => {
                                mean_ci95(&seeds.iter().map(|r| r.mean as f64).collect::<Vec<_>>())
                            }
                        };
                        // A distance is never negative; the t interval can be.
                        i.lo = i.lo.max(0.0);
                        i
                    })
                    .collect()
            })
            .collect();
        // Per row and column: each seed's per-start distances beside e2e's from the same starts.
        let dist: Vec<Vec<Vec<Vec<f64>>>> = msf
            .iter()
            .map(|row| {
                row.iter()
                    .map(|seeds| seeds.iter().map(f64s).collect())
                    .collect()
            })
            .collect();
        let paired = |row: usize, col: usize| -> Vec<Paired> {
            dist[row][col]
                .iter()
                .zip(&dist[row][0])
                .map(|(num, den)| Paired { num, den })
                .collect()
        };
        let ratios = (0..msf.len())
            .map(|r| {
                (0..COLS.len())
                    .map(|c| ratio_ci95(&[paired(r, c)], RESAMPLES, BOOTSTRAP_SEED))
                    .collect()
            })
            .collect();
        let overall = (0..COLS.len())
            .map(|c| {
                let per_row: Vec<Vec<Paired>> = (0..msf.len()).map(|r| paired(r, c)).collect();
                ratio_ci95(&per_row, RESAMPLES, BOOTSTRAP_SEED)
            })
            .collect();
        Table {
            rows,
            cells,
            ratios,
            overall,
        }
    }

    fn markdown(&self, cfg: &Config, seeds: usize) -> String {
        let mut md = format!(
            "# navrl experiment: preset {}, Mean Safe Flight (m) over {} fixed starts, {seeds} seed{}\n\n",
            cfg.preset,
            cfg.eval.starts,
            if seeds == 1 { "" } else { "s" }
        );
        let _ = writeln!(md, "| environment | action space | {} |", COLS.join(" | "));
        let _ = writeln!(md, "|---|---|{}", "---:|".repeat(COLS.len()));
        for ((env, v), cells) in self.rows.iter().zip(&self.cells) {
            let cells: Vec<String> = cells.iter().map(metres).collect();
            let _ = writeln!(md, "| {env} | {v} | {} |", cells.join(" | "));
        }
        let overall: Vec<String> = self.overall.iter().map(percent).collect();
        let _ = writeln!(md, "| mean of MSF / e2e MSF | | {} |", overall.join(" | "));
        let _ = writeln!(
            md,
            "\nIn brackets: 95 % intervals; MSF {} and cut at 0; ratios by a bootstrap over seeds and the starts \
             within each ({RESAMPLES} resamples, each row's ratio pooled over its seeds). * marks an \
             interval that includes the paper's {:.0} % (its claim for last4).",
            if seeds == 1 {
                "across the starts (t)"
            } else {
                "across the seeds' means (t)"
            },
            PAPER_RATIO * 100.0
        );
        let _ = writeln!(
            md,
            "\n| environment | action space | {} |",
            COLS[1..].join(" / e2e | ") + " / e2e"
        );
        let _ = writeln!(md, "|---|---|{}", "---:|".repeat(COLS.len() - 1));
        for ((env, v), ratios) in self.rows.iter().zip(&self.ratios) {
            let r: Vec<String> = ratios[1..].iter().map(percent).collect();
            let _ = writeln!(md, "| {env} | {v} | {} |", r.join(" | "));
        }
        let _ = writeln!(
            md,
            "\nmsf_normalized.png: MSF / e2e MSF per row with its interval, one bar per column ({}).",
            COLS.join(", ")
        );
        md
    }

    fn csv(&self) -> Result<Vec<u8>> {
        let mut csv = csv::Writer::from_writer(vec![]);
        let mut header = vec!["environment".to_string(), "action_space".into()];
        for c in COLS {
            header.extend(
                [c, "_lo", "_hi", "_ratio", "_ratio_lo", "_ratio_hi"].map(|s| {
                    if s == c {
                        s.to_string()
                    } else {
                        format!("{c}{s}")
                    }
                }),
            );
        }
        csv.write_record(&header)?;
        for (((env, v), cells), ratios) in self.rows.iter().zip(&self.cells).zip(&self.ratios) {
            let mut rec = vec![env.clone(), v.to_string()];
            for (m, r) in cells.iter().zip(ratios) {
                rec.extend([m.value, m.lo, m.hi, r.value, r.lo, r.hi].map(|x| format!("{x:.4}")));
            }
            csv.write_record(&rec)?;
        }
        Ok(csv.into_inner()?)
    }

    fn normalised(&self) -> Vec<(String, Vec<f64>)> {
        self.rows
            .iter()
            .zip(&self.ratios)
            .map(|((env, v), r)| (format!("{env} {v}"), r.iter().map(|i| i.value).collect()))
            .collect()
    }

    fn normalised_bounds(&self) -> Vec<Vec<(f64, f64)>> {
        self.ratios
            .iter()
            .map(|r| r.iter().map(|i| (i.lo, i.hi)).collect())
            .collect()
    }
}

/// "10.3 [7.1, 13.5]"; one value alone has no interval.
fn metres(i: &Interval) -> String {
    if i.lo.is_finite() {
        format!("{:.1} [{:.1}, {:.1}]", i.value, i.lo, i.hi)
    } else {
        format!("{:.1}", i.value)
    }
}

/// "94% [80, 110]*", the star when the interval includes the paper's ratio.
fn percent(i: &Interval) -> String {
    let star = if i.contains(PAPER_RATIO) { "*" } else { "" };
    format!(
        "{:.0}% [{:.0}, {:.0}]{star}",
        100.0 * i.value,
        100.0 * i.lo,
        100.0 * i.hi
    )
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
