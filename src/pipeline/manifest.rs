//! `OUT/experiment.toml`: what an experiment folder is (its rows, seeds and resolved config),
//! written by every command that works on one, so `navrl report OUT` can merge whatever has
//! finished without the command line that started it.

use std::path::Path;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use crate::config::Config;
use crate::durable;
use crate::env::ActionVariant;

pub const MANIFEST: &str = "experiment.toml";

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    /// (environment, action space), in the table's order.
    rows: Vec<(String, ActionVariant)>,
    /// Empty: one seed (the config's), runs directly in the folder.
    seeds: Vec<u64>,
    config: Config,
}

/// An experiment folder's rows, seeds and config.
pub struct Experiment {
    pub cfg: Config,
    pub rows: Vec<(String, ActionVariant)>,
    pub seeds: Vec<u64>,
}

/// Writes (or rewrites) the folder's manifest. Concurrent tasks all write the same text, so
/// each writes its own temporary file and renames it: a reader never sees half of one. The
/// name holds the process and a per-process count, since tasks also run as threads of one
/// process (and one thread's rename would take the other's file away).
pub fn write(
    cfg: &Config,
    out: &Path,
    rows: &[(String, ActionVariant)],
    seeds: &[u64],
) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    durable::write_file(out.join(MANIFEST), to_text(cfg, rows, seeds)?)
}

/// `experiment.toml`'s text.
pub fn to_text(cfg: &Config, rows: &[(String, ActionVariant)], seeds: &[u64]) -> Result<String> {
    let m = Manifest {
        rows: rows.to_vec(),
        seeds: seeds.to_vec(),
        config: cfg.clone(),
    };
    Ok(toml::to_string_pretty(&m)?)
}

/// The experiment a folder holds, `None` when it has no manifest (not an experiment folder).
pub fn read(out: &Path) -> Result<Option<Experiment>> {
    let path = out.join(MANIFEST);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    parse(&text)
        .map(Some)
        .with_context(|| format!("corrupt experiment manifest {}", path.display()))
}

/// An experiment from `experiment.toml`'s text.
pub fn parse(text: &str) -> Result<Experiment> {
    let m: Manifest = toml::from_str(text)?;
    Ok(Experiment {
        rows: m.rows,
        seeds: m.seeds,
        cfg: m.config,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::experiment::parse_rows;

    #[test]
    fn a_manifest_reads_back_as_written() {
        let dir = tempfile::tempdir().unwrap();
        assert!(read(dir.path()).unwrap().is_none());
        let cfg = Config::load("tiny", &["eval.starts=3".into()]).unwrap();
        let rows = parse_rows("condo:rotated,cloud:dilated").unwrap();
        write(&cfg, dir.path(), &rows, &[4, 5]).unwrap();
        let e = read(dir.path()).unwrap().unwrap();
        assert_eq!((e.rows, e.seeds), (rows, vec![4, 5]));
        assert_eq!(e.cfg, cfg);
        std::fs::write(dir.path().join(MANIFEST), "rows = 3").unwrap();
        assert!(read(dir.path()).is_err());
    }

    #[test]
    fn threads_writing_one_manifest_at_once_all_succeed() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = Config::load("tiny", &[]).unwrap();
        let rows = parse_rows("condo:normal").unwrap();
        std::thread::scope(|s| {
            let writers: Vec<_> = (0..8)
                .map(|_| s.spawn(|| (0..20).try_for_each(|_| write(&cfg, dir.path(), &rows, &[1]))))
                .collect();
            for w in writers {
                w.join().unwrap().unwrap();
            }
        });
        assert_eq!(read(dir.path()).unwrap().unwrap().rows, rows);
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(left.len(), 1, "temporary files left behind");
    }
}
