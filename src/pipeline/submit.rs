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
use crate::durable;
use crate::env::ActionVariant;

/// What the tasks run: this binary, the config and the matrix's flags.
pub struct TaskCommand<'a> {
    pub navrl: PathBuf,
    pub out: &'a Path,
    pub rows: &'a [(String, ActionVariant)],
    pub seeds: &'a [u64],
}

impl TaskCommand<'_> {
    /// The task's command as arguments (no shell: every value stays one argument).
    fn argv(&self, config: &Path, stage: &str) -> Vec<String> {
        let rows: Vec<String> = self.rows.iter().map(|(e, v)| format!("{e}:{v}")).collect();
        let mut a = vec![
            self.navrl.display().to_string(),
            "experiment".into(),
            "-c".into(),
            config.display().to_string(),
            "--out".into(),
            self.out.display().to_string(),
            "--rows".into(),
            rows.join(","),
        ];
        if !self.seeds.is_empty() {
            let seeds: Vec<String> = self.seeds.iter().map(u64::to_string).collect();
            a.extend(["--seeds".into(), seeds.join(",")]);
        }
        a.extend(["--task".into(), stage.into()]);
        a
    }
}

/// One word for bash: single-quoted, a quote inside closed, escaped and reopened. Inside
/// single quotes nothing expands (`$()`, backquotes, `$VAR`) and a newline is literal.
fn quote(word: &str) -> String {
    format!("'{}'", word.replace('\'', r"'\''"))
}

fn write_config(cfg: &Config, dir: &Path) -> Result<PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let path = dir.join("config.toml");
    durable::write_file(&path, cfg.to_toml()?)?;
    Ok(path)
}

/// A stage's sbatch script: the array's size in a directive (a number), the task's command
/// with each argument quoted. Paths go to sbatch as arguments, never into a directive, where
/// a newline in one would start a directive of its own.
fn sbatch_script(stage: &str, n: usize, argv: &[String]) -> String {
    let line: Vec<String> = argv.iter().map(|a| quote(a)).collect();
    format!(
        "#!/bin/bash\n\
         # navrl experiment, stage {stage}: {n} task(s); the index is SLURM_ARRAY_TASK_ID.\n\
         #SBATCH --job-name=navrl-{stage}\n\
         #SBATCH --array=0-{last}\n\
         #SBATCH --cpus-per-task=1\n\
         set -euo pipefail\n\
         exec {line}\n",
        last = n.saturating_sub(1),
        line = line.join(" "),
    )
}

/// Writes `OUT/slurm/<stage>.sbatch` for every stage; returns (stage, script, log pattern).
pub fn write_slurm(cfg: &Config, cmd: &TaskCommand) -> Result<Vec<(String, PathBuf, PathBuf)>> {
    let dir = cmd.out.join("slurm");
    let config = write_config(cfg, &dir)?;
    let n_seeds = seed_roots(cfg, cmd.out, cmd.seeds).len();
    let mut scripts = vec![];
    for stage in STAGES {
        let n = tasks(stage, n_seeds, cmd.rows.len()).len();
        let script = dir.join(format!("{}.sbatch", stage.name()));
        let log = dir.join(format!("{}-%A_%a.log", stage.name()));
        let body = sbatch_script(stage.name(), n, &cmd.argv(&config, stage.name()));
        durable::write_file(&script, body)?;
        scripts.push((stage.name().to_string(), script, log));
    }
    Ok(scripts)
}

/// Writes the stages' sbatch scripts and submits them in stage order; returns the job ids.
pub fn submit_slurm(
    cfg: &Config,
    cmd: &TaskCommand,
    sbatch_args: &[String],
) -> Result<Vec<(String, String)>> {
    let mut jobs: Vec<(String, String)> = vec![];
    for (stage, script, log) in write_slurm(cfg, cmd)? {
        let mut sbatch = Command::new("sbatch");
        sbatch
            .arg("--parsable")
            .arg("--output")
            .arg(&log)
            .args(sbatch_args);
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
        jobs.push((stage, id));
    }
    Ok(jobs)
}

/// An Indexed Job running `argv` directly (no shell) with the output folder mounted at `mount`
/// from the volume claim `claim`: built as data, so no value can change the manifest's shape.
fn indexed_job(
    name: &str,
    n: usize,
    image: &str,
    argv: &[String],
    mount: &str,
    claim: &str,
) -> serde_json::Value {
    serde_json::json!({
        "apiVersion": "batch/v1",
        "kind": "Job",
        "metadata": { "name": name },
        "spec": {
            "completionMode": "Indexed",
            "completions": n,
            "parallelism": n,
            "backoffLimitPerIndex": 2,
            "maxFailedIndexes": 0,
            "template": { "spec": {
                "restartPolicy": "Never",
                "containers": [{
                    "name": "navrl",
                    "image": image,
                    "command": argv,
                    "resources": { "requests": { "cpu": "1" } },
                    "volumeMounts": [{ "name": "shared", "mountPath": mount }],
                }],
                "volumes": [{
                    "name": "shared",
                    "persistentVolumeClaim": { "claimName": claim },
                }],
            }},
        },
    })
}

/// Writes `OUT/k8s/<stage>.json` (Indexed Jobs, JSON manifests as Kubernetes accepts them)
/// and `OUT/k8s/apply.sh`; returns the files. `image` runs navrl with the output folder
/// mounted at the same path from `claim` (a ReadWriteMany persistent volume claim).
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
        let job = indexed_job(
            &name,
            n,
            image,
            &cmd.argv(&config, stage.name()),
            &cmd.out.display().to_string(),
            claim,
        );
        let path = dir.join(format!("{}.json", stage.name()));
        durable::write_file(&path, serde_json::to_string_pretty(&job)?)?;
        let _ = writeln!(
            apply,
            "kubectl apply -f {s}.json\nkubectl wait --for=condition=complete --timeout=-1s job/{name}",
            s = stage.name()
        );
        files.push(path);
    }
    let script = dir.join("apply.sh");
    durable::write_file(&script, apply)?;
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
        let lastk: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join("k8s/lastk.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(lastk["spec"]["completionMode"], "Indexed");
        assert_eq!(lastk["spec"]["completions"], 6);
        let argv = &lastk["spec"]["template"]["spec"]["containers"][0]["command"];
        let tail: Vec<&str> = argv.as_array().unwrap()[8..]
            .iter()
            .map(|a| a.as_str().unwrap())
            .collect();
        assert_eq!(tail, ["--seeds", "1,2", "--task", "lastk"]);
        let apply = std::fs::read_to_string(dir.path().join("k8s/apply.sh")).unwrap();
        let order: Vec<usize> = ["meta.json", "e2e.json", "lastk.json", "report.json"]
            .iter()
            .map(|f| apply.find(f).unwrap())
            .collect();
        assert!(order.windows(2).all(|w| w[0] < w[1]), "{apply}");
        // The config the tasks load is this one.
        let written = dir.path().join("k8s/config.toml");
        let back = Config::load(written.to_str().unwrap(), &[]).unwrap();
        assert_eq!(back.to_toml().unwrap(), cfg.to_toml().unwrap());
    }

    /// Quotes, newlines, `$()` and backquotes in every value a user gives.
    const HOSTILE: &str = "a'b\"c\nd $(touch PWNED) `touch PWNED2` ${HOME}; rm -rf x #";

    #[test]
    fn hostile_values_are_inert_in_manifests_and_scripts() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join(HOSTILE);
        let cfg = Config::load("tiny", &[]).unwrap();
        let rows = vec![("condo".to_string(), ActionVariant::Rotated)];
        // A stand-in for navrl that writes its arguments one per NUL-terminated record.
        let navrl = tmp.path().join("args.sh");
        std::fs::write(
            &navrl,
            "#!/bin/bash\nfor a in \"$@\"; do printf '%s\\0' \"$a\"; done > \"$ARGS_OUT\"\n",
        )
        .unwrap();
        std::fs::set_permissions(&navrl, std::os::unix::fs::PermissionsExt::from_mode(0o755))
            .unwrap();
        let cmd = TaskCommand {
            navrl: navrl.clone(),
            out: &out,
            rows: &rows,
            seeds: &[],
        };
        let files = write_k8s(&cfg, &cmd, HOSTILE, HOSTILE).unwrap();
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&files[0]).unwrap()).unwrap();
        let c = &meta["spec"]["template"]["spec"]["containers"][0];
        assert_eq!(c["image"], HOSTILE);
        assert_eq!(c["volumeMounts"][0]["mountPath"], out.display().to_string());
        assert_eq!(
            meta["spec"]["template"]["spec"]["volumes"][0]["persistentVolumeClaim"]["claimName"],
            HOSTILE
        );
        let config = out.join("k8s/config.toml");
        assert_eq!(c["command"], serde_json::json!(cmd.argv(&config, "meta")));

        // The sbatch script, run by bash as Slurm would run it: the same arguments arrive,
        // nothing is executed on the way.
        let scripts = write_slurm(&cfg, &cmd).unwrap();
        let (_, script, _) = &scripts[0];
        let got = tmp.path().join("got");
        let status = std::process::Command::new("bash")
            .arg(script)
            .current_dir(tmp.path())
            .env("ARGS_OUT", &got)
            .status()
            .unwrap();
        assert!(status.success());
        let args: Vec<String> = std::fs::read(&got)
            .unwrap()
            .split(|&b| b == 0)
            .filter(|a| !a.is_empty())
            .map(|a| String::from_utf8(a.to_vec()).unwrap())
            .collect();
        let config = out.join("slurm/config.toml");
        assert_eq!(args, cmd.argv(&config, "meta")[1..]);
        assert!(!tmp.path().join("PWNED").exists() && !tmp.path().join("PWNED2").exists());
        let text = std::fs::read_to_string(script).unwrap();
        assert!(
            text.lines()
                .filter(|l| l.starts_with("#SBATCH"))
                .all(|l| !l.contains("PWNED")),
            "{text}"
        );
    }
}
