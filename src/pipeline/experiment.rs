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
use super::train::{finetune_or_reuse, finished_run, meta_phase, run_or_reuse};
use super::{manifest, report};
use crate::config::Config;
use crate::durable;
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
    manifest::write(cfg, out, rows, seeds)?;
    let lib = Library::from_config(&cfg.library)?;
    for (c, dir) in &seed_roots(cfg, out, seeds) {
        run_or_reuse(c, &meta_run(dir), meta_phase(c, &lib, resume))?;
        for (env, variant) in rows {
            let mut c = c.clone();
            c.actions.variant = *variant;
            for tt in TrainType::PAPER {
                finetune_or_reuse(&c, dir, env, *variant, tt, resume)?;
            }
        }
    }
    Ok(merge(cfg, out, rows, seeds)?.markdown)
}

/// `navrl report DIR`: an experiment folder's merged tables, or a folder of runs' report;
/// `window` defaults to the experiment's `finetune.return_window`, else 20 episodes.
pub fn report_folder(dir: &Path, window: Option<usize>) -> Result<String> {
    if !dir.is_dir() {
        bail!("{} is not a folder", dir.display());
    }
    let Some(e) = manifest::read(dir)? else {
        let md = report::report(dir, window.unwrap_or(20))?;
        return Ok(format!(
            "{md}wrote {}/report.md and returns.png (and probes.png for probing runs)\n",
            dir.display()
        ));
    };
    let mut cfg = e.cfg;
    if let Some(w) = window {
        cfg.finetune.return_window = w;
    }
    let m = merge(&cfg, dir, &e.rows, &e.seeds)?;
    Ok(format!(
        "{}\n{} of {} cells x seeds finished; wrote {d}/msf.md, msf.csv, msf_normalized.png and \
         each seed's report.md\n",
        m.markdown,
        m.finished,
        m.total,
        d = dir.display()
    ))
}

/// The tables of an experiment folder so far.
pub struct Merged {
    pub markdown: String,
    /// Cells x seeds finished (a seed's meta run counts once per row), of `total`.
    pub finished: usize,
    pub total: usize,
}

/// The MSF of every finished run of the matrix and the tables over them (`msf.md`, `msf.csv`,
/// `msf_normalized.png` and each seed's run report): a cell some seeds have not finished
/// counts the ones that have, and says how many.
pub fn merge(
    cfg: &Config,
    out: &Path,
    rows: &[(String, ActionVariant)],
    seeds: &[u64],
) -> Result<Merged> {
    let roots = seed_roots(cfg, out, seeds);
    // msf[row][column][seed]: that seed's MSF of the cell, if its run has finished.
    let mut msf: Vec<Vec<Vec<Option<MsfResult>>>> = vec![vec![vec![]; COLS.len()]; rows.len()];
    for (c, dir) in &roots {
        for (cells, (env, variant)) in msf.iter_mut().zip(rows) {
            let mut c = c.clone();
            c.actions.variant = *variant;
            let runs = TrainType::PAPER
                .into_iter()
                .map(|tt| finetune_run(dir, env, *variant, tt))
                .chain([meta_run(dir)]);
            for (cell, run) in cells.iter_mut().zip(runs) {
                cell.push(match finished_run(&run) {
                    Some(_) => Some(msf_of(&c, Some(&run), env, c.eval.starts)?),
                    None => None,
                });
            }
        }
    }
    let table = Table::new(rows, &msf, roots.len());
    let (finished, total) = table.finished();
    let md = table.markdown(cfg);
    durable::write_file(out.join("msf.md"), &md)?;
    durable::write_file(out.join("msf.csv"), table.csv()?)?;
    grouped_bar_chart(
        "Mean Safe Flight normalised to e2e (95 % bootstrap intervals)",
        &COLS,
        &table.normalised(),
        &table.normalised_bounds(),
    )
    .save(out.join("msf_normalized.png"))?;
    for (_, dir) in &roots {
        if report::holds_runs(dir) {
            report::report(dir, cfg.finetune.return_window)?;
        }
    }
    Ok(Merged {
        markdown: md,
        finished,
        total,
    })
}

const COLS: [&str; 5] = ["e2e", "last4", "last3", "last2", "meta"];
/// Bootstrap resamples for the ratio intervals, and their seed (fixed: the same table twice).
const RESAMPLES: usize = 2000;
const BOOTSTRAP_SEED: u64 = 7;

/// The matrix's figures: per cell the MSF with its interval, per cell and overall the ratio
/// to e2e with its bootstrap interval; over the seeds whose runs have finished.
struct Table<'a> {
    rows: &'a [(String, ActionVariant)],
    seeds: usize,
    /// [row][column]: how many seeds have finished the cell.
    counts: Vec<Vec<usize>>,
    /// [row][column]: MSF, across seeds (across starts with one seed); NaN with none.
    cells: Vec<Vec<Interval>>,
    /// [row][column]: MSF / e2e MSF, over the seeds that finished both.
    ratios: Vec<Vec<Interval>>,
    /// [column]: the mean over rows of MSF / e2e MSF.
    overall: Vec<Interval>,
}

const NONE: Interval = Interval {
    value: f64::NAN,
    lo: f64::NAN,
    hi: f64::NAN,
};

impl<'a> Table<'a> {
    fn new(
        rows: &'a [(String, ActionVariant)],
        msf: &[Vec<Vec<Option<MsfResult>>>],
        seeds: usize,
    ) -> Self {
        let f64s = |r: &MsfResult| r.distances.iter().map(|&d| d as f64).collect::<Vec<_>>();
        let counts = msf
            .iter()
            .map(|row| row.iter().map(|s| s.iter().flatten().count()).collect())
            .collect();
        let cells = msf
            .iter()
            .map(|row| {
                row.iter()
                    .map(|seeds| {
                        let done: Vec<&MsfResult> = seeds.iter().flatten().collect();
                        let mut i = match done.as_slice() {
                            [] => return NONE,
                            [one] => mean_ci95(&f64s(one)),
                            _ => mean_ci95(&done.iter().map(|r| r.mean as f64).collect::<Vec<_>>()),
                        };
                        // A distance is never negative; the t interval can be.
                        i.lo = i.lo.max(0.0);
                        i
                    })
                    .collect()
            })
            .collect();
        // Per row, column and seed: the per-start distances, if that run has finished.
        let dist: Vec<Vec<Vec<Option<Vec<f64>>>>> = msf
            .iter()
            .map(|row| {
                row.iter()
                    .map(|seeds| seeds.iter().map(|r| r.as_ref().map(f64s)).collect())
                    .collect()
            })
            .collect();
        // Each seed's distances beside e2e's from the same starts, where both have finished.
        let paired = |row: usize, col: usize| -> Vec<Paired> {
            dist[row][col]
                .iter()
                .zip(&dist[row][0])
                .filter_map(|(num, den)| {
                    Some(Paired {
                        num: num.as_ref()?,
                        den: den.as_ref()?,
                    })
                })
                .collect()
        };
        let ratio = |per_row: Vec<Vec<Paired>>| {
            let per_row: Vec<Vec<Paired>> = per_row.into_iter().filter(|p| !p.is_empty()).collect();
            if per_row.is_empty() {
                NONE
            } else {
                ratio_ci95(&per_row, RESAMPLES, BOOTSTRAP_SEED)
            }
        };
        let ratios = (0..msf.len())
            .map(|r| (0..COLS.len()).map(|c| ratio(vec![paired(r, c)])).collect())
            .collect();
        let overall = (0..COLS.len())
            .map(|c| ratio((0..msf.len()).map(|r| paired(r, c)).collect()))
            .collect();
        Table {
            rows,
            seeds,
            counts,
            cells,
            ratios,
            overall,
        }
    }

    /// Runs finished, of all.
    fn finished(&self) -> (usize, usize) {
        let done = self.counts.iter().flatten().sum();
        (done, self.counts.len() * COLS.len() * self.seeds)
    }

    fn markdown(&self, cfg: &Config) -> String {
        let seeds = self.seeds;
        let mut md = format!(
            "# navrl experiment: preset {}, Mean Safe Flight (m) over {} fixed starts, {seeds} seed{}\n\n",
            cfg.preset,
            cfg.eval.starts,
            if seeds == 1 { "" } else { "s" }
        );
        let _ = writeln!(md, "| environment | action space | {} |", COLS.join(" | "));
        let _ = writeln!(md, "|---|---|{}", "---:|".repeat(COLS.len()));
        for (((env, v), cells), counts) in self.rows.iter().zip(&self.cells).zip(&self.counts) {
            let cells: Vec<String> = cells
                .iter()
                .zip(counts)
                .map(|(i, &n)| match n {
                    0 => "-".to_string(),
                    n if n < seeds => format!("{} ({n}/{seeds} seeds)", metres(i)),
                    _ => metres(i),
                })
                .collect();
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
        let (done, all) = self.finished();
        if done < all {
            let _ = writeln!(
                md,
                "\nPartial: {done} of {all} cells x seeds have finished; a cell counts its finished \
                 seeds (\"-\": none yet), a ratio the seeds that finished both it and e2e."
            );
        }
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
                [
                    c,
                    "_lo",
                    "_hi",
                    "_ratio",
                    "_ratio_lo",
                    "_ratio_hi",
                    "_seeds",
                ]
                .map(|s| {
                    if s == c {
                        s.to_string()
                    } else {
                        format!("{c}{s}")
                    }
                }),
            );
        }
        csv.write_record(&header)?;
        let rows = self
            .rows
            .iter()
            .zip(&self.cells)
            .zip(&self.ratios)
            .zip(&self.counts);
        for ((((env, v), cells), ratios), counts) in rows {
            let mut rec = vec![env.clone(), v.to_string()];
            for ((m, r), n) in cells.iter().zip(ratios).zip(counts) {
                rec.extend([m.value, m.lo, m.hi, r.value, r.lo, r.hi].map(|x| format!("{x:.4}")));
                rec.push(n.to_string());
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
    if i.value.is_nan() {
        "-".into()
    } else if i.lo.is_finite() {
        format!("{:.1} [{:.1}, {:.1}]", i.value, i.lo, i.hi)
    } else {
        format!("{:.1}", i.value)
    }
}

/// "94% [80, 110]*", the star when the interval includes the paper's ratio.
fn percent(i: &Interval) -> String {
    if i.value.is_nan() {
        return "-".into();
    }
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
