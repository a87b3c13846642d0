//! `navrl experiment --submit slurm|k8s`: the job graph handed to the engine a cluster runs.
//!
//! Slurm: one sbatch array script per stage in `OUT/slurm/`, submitted through the real
//! `sbatch --parsable`, each stage after the previous one (`--dependency=afterok`). Kubernetes:
//! one Indexed Job manifest per stage in `OUT/k8s/` and a script that applies them in order,
//! waiting for each; written, not applied. Every task runs `navrl experiment --task` with the
//! resolved config written beside the scripts, so all tasks train what this call would.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context, Result};

use super::job_graph::{tasks, STAGES};
use super::names::seed_roots;
use crate::config::Config;
use crate::env::ActionVariant;

/// What the tasks run: this binary, the config and the matrix's flags.
pub struct TaskCommand<'a> {
    pub navrl: PathBuf,
    pub out: &'a Path,
    pub rows: &'a [(String, ActionVariant)],
    pub seeds: &'a [u64],
}

impl TaskCommand<'_> {
    fn line(&self, config: &Path, stage: &str) -> String {
        let rows: Vec<String> = self.rows.iter().map(|(e, v)| format!("{e}:{v}")).collect();
        let mut s = format!(
            "{} experiment -c {} --out {} --rows {}",
            quote(&self.navrl),
            quote(config),
            quote(self.out),
            rows.join(",")
        );
        if !self.seeds.is_empty() {
            let seeds: Vec<String> = self.seeds.iter().map(u64::to_string).collect();
            let _ = write!(s, " --seeds {}", seeds.join(","));
        }
        let _ = write!(s, " --task {stage}");
        s
    }
}

fn quote(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', r"'\''"))
}

fn write_config(cfg: &Config, dir: &Path) -> Result<PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let path = dir.join("config.toml");
    std::fs::write(&path, cfg.to_toml()?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(path)
}

/// Writes `OUT/slurm/<stage>.sbatch` and submits them in stage order; returns the job ids.
pub fn submit_slurm(
    cfg: &Config,
    cmd: &TaskCommand,
    sbatch_args: &[String],
) -> Result<Vec<(String, String)>> {
    let dir = cmd.out.join("slurm");
    let config = write_config(cfg, &dir)?;
    let n_seeds = seed_roots(cfg, cmd.out, cmd.seeds).len();
    let mut jobs: Vec<(String, String)> = vec![];
    for stage in STAGES {
        let n = tasks(stage, n_seeds, cmd.rows.len()).len();
        let script = dir.join(format!("{}.sbatch", stage.name()));
        let log = dir.join(format!("{}-%A_%a.log", stage.name()));
        let body = format!(
            "#!/bin/bash\n\
             # navrl experiment, stage {name}: {n} task(s); the index is SLURM_ARRAY_TASK_ID.\n\
             #SBATCH --job-name=navrl-{name}\n\
             #SBATCH --array=0-{last}\n\
             #SBATCH --output={log}\n\
             #SBATCH --cpus-per-task=1\n\
             set -euo pipefail\n\
             exec {line}\n",
            name = stage.name(),
            last = n - 1,
            log = log.display(),
            line = cmd.line(&config, stage.name()),
        );
        std::fs::write(&script, body)
            .with_context(|| format!("cannot write {}", script.display()))?;
        let mut sbatch = Command::new("sbatch");
        sbatch.arg("--parsable").args(sbatch_args);
        if let Some((_, prev)) = jobs.last() {
            sbatch.arg(format!("--dependency=afterok:{prev}"));
        }
        let out = sbatch
            .arg(&script)
            .output()
            .context("cannot run sbatch (is Slurm installed and this a submit host?)")?;
        if !out.status.success() {
            bail!(
                "sbatch {} failed: {}",
                script.display(),
                String::from_utf8_lossy(&out.stderr).trim()
            );
        }
        // --parsable prints "jobid" or "jobid;cluster".
        let id = String::from_utf8_lossy(&out.stdout)
            .trim()
            .split(';')
            .next()
            .unwrap_or_default()
            .to_string();
        if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
            bail!(
                "sbatch printed no job id for {}: {:?}",
                script.display(),
                String::from_utf8_lossy(&out.stdout)
            );
        }
        jobs.push((stage.name().to_string(), id));
    }
    Ok(jobs)
}

/// Writes `OUT/k8s/<stage>.yaml` (Indexed Jobs) and `OUT/k8s/apply.sh`; returns the files.
/// `image` runs navrl with the output folder mounted at the same path from `claim` (a
/// ReadWriteMany persistent volume claim).
pub fn write_k8s(
    cfg: &Config,
    cmd: &TaskCommand,
    image: &str,
    claim: &str,
) -> Result<Vec<PathBuf>> {
    let dir = cmd.out.join("k8s");
    let config = write_config(cfg, &dir)?;
    let n_seeds = seed_roots(cfg, cmd.out, cmd.seeds).len();
    let mut files = vec![];
    let mut apply = String::from(
        "#!/bin/bash\n# Applies the stages in order, each after the previous one completed.\nset -euo pipefail\ncd \"$(dirname \"$0\")\"\n",
    );
    for stage in STAGES {
        let n = tasks(stage, n_seeds, cmd.rows.len()).len();
        let name = format!("navrl-{}", stage.name());
        let line = cmd.line(&config, stage.name()).replace('"', "\\\"");
        let yaml = format!(
            "# navrl experiment, stage {stage}: {n} task(s); the index is JOB_COMPLETION_INDEX.\n\
             apiVersion: batch/v1\n\
             kind: Job\n\
             metadata:\n  name: {name}\n\
             spec:\n  completionMode: Indexed\n  completions: {n}\n  parallelism: {n}\n  backoffLimitPerIndex: 2\n  maxFailedIndexes: 0\n\
             \x20 template:\n    spec:\n      restartPolicy: Never\n      containers:\n\
             \x20       - name: navrl\n          image: {image}\n          command: [\"/bin/sh\", \"-c\", \"{line}\"]\n\
             \x20         resources:\n            requests:\n              cpu: \"1\"\n\
             \x20         volumeMounts:\n            - name: shared\n              mountPath: {mount}\n\
             \x20     volumes:\n        - name: shared\n          persistentVolumeClaim:\n            claimName: {claim}\n",
            stage = stage.name(),
            mount = cmd.out.display(),
        );
        let path = dir.join(format!("{}.yaml", stage.name()));
        std::fs::write(&path, yaml).with_context(|| format!("cannot write {}", path.display()))?;
        let _ = writeln!(
            apply,
            "kubectl apply -f {s}.yaml\nkubectl wait --for=condition=complete --timeout=-1s job/{name}",
            s = stage.name()
        );
        files.push(path);
    }
    let script = dir.join("apply.sh");
    std::fs::write(&script, apply).with_context(|| format!("cannot write {}", script.display()))?;
    files.push(script);
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn k8s_manifests_have_one_indexed_job_per_stage_with_its_count() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = Config::load("tiny", &[]).unwrap();
        let rows = vec![("condo".to_string(), ActionVariant::Rotated)];
        let cmd = TaskCommand {
            navrl: PathBuf::from("/usr/local/bin/navrl"),
            out: dir.path(),
            rows: &rows,
            seeds: &[1, 2],
        };
        let files = write_k8s(&cfg, &cmd, "navrl:latest", "navrl-runs").unwrap();
        assert_eq!(files.len(), 5);
        let lastk = std::fs::read_to_string(dir.path().join("k8s/lastk.yaml")).unwrap();
        assert!(
            lastk.contains("completionMode: Indexed") && lastk.contains("completions: 6"),
            "{lastk}"
        );
        assert!(lastk.contains("--seeds 1,2 --task lastk\""), "{lastk}");
        let apply = std::fs::read_to_string(dir.path().join("k8s/apply.sh")).unwrap();
        let order: Vec<usize> = ["meta.yaml", "e2e.yaml", "lastk.yaml", "report.yaml"]
            .iter()
            .map(|f| apply.find(f).unwrap())
            .collect();
        assert!(order.windows(2).all(|w| w[0] < w[1]), "{apply}");
        // The config the tasks load is this one.
        let written = dir.path().join("k8s/config.toml");
        let back = Config::load(written.to_str().unwrap(), &[]).unwrap();
        assert_eq!(back.to_toml().unwrap(), cfg.to_toml().unwrap());
    }
}
