//! One function per command: typed flags in, a library call, what it did printed.

use std::path::Path;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use navrl::fly::{self, StopReason};
use navrl::picture::record_flight;
use navrl::pipeline::export::{self, export_onnx, Source};
use navrl::pipeline::{
    self, experiment, job_graph, manifest, model_info, names, profile, sim_tools, submit,
};
use navrl::store::{load_policy, policy_weights, RunState};
use navrl::tello::fake::FakeOptions;

use super::flags::*;

pub fn envs(cfg: ConfigArgs) -> Result<()> {
    print!("{}", sim_tools::envs_table(&cfg.load()?)?);
    Ok(())
}

pub fn export(a: ExportArgs) -> Result<()> {
    let from = match (&a.run, &a.checkpoint) {
        (Some(run), _) => Source::Run(run),
        (None, Some(p)) => Source::Checkpoint(p),
        (None, None) => bail!("give --run DIR or --checkpoint FILE"),
    };
    let (weights, h) = export_onnx(from, &a.onnx)?;
    if let Some(n) = a.fixture {
        let (frames, q) = export::fixture(&weights, n)?;
        std::fs::write(a.onnx.with_extension("frames.u8"), frames)?;
        let q: Vec<u8> = q.iter().flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(a.onnx.with_extension("q.f32"), q)?;
    }
    println!(
        "wrote {} from {} ({} preset, {} actions, {}, step {})",
        a.onnx.display(),
        weights.display(),
        h.preset,
        h.actions,
        h.train_type,
        h.step
    );
    Ok(())
}

pub fn model(cfg: ConfigArgs) -> Result<()> {
    print!("{}", model_info::model_table(&cfg.load()?)?);
    Ok(())
}

pub fn export_mesh(a: ExportMeshArgs) -> Result<()> {
    if a.out.extension().is_none_or(|e| e != "glb") {
        bail!(
            "--out {}: export-mesh writes binary glTF, name it *.glb",
            a.out.display()
        );
    }
    let e = sim_tools::export_mesh(&a.cfg.load()?, &a.env, &a.out)?;
    println!(
        "wrote {} ({} triangles, {} textures, {} KB) and {}, the world {} that loads it back \
         (its folder in library.env_dirs)",
        a.out.display(),
        e.triangles,
        e.textures,
        e.bytes / 1024,
        e.env_file.display(),
        e.env_name
    );
    Ok(())
}

pub fn render(a: RenderArgs) -> Result<()> {
    let (files, renderer) = sim_tools::render_start(&a.cfg.load()?, &a.at.env, a.at.start, &a.out)?;
    println!("renderer: {renderer}");
    for p in files {
        println!("wrote {}", p.display());
    }
    Ok(())
}

fn print_run(what: &str, s: &RunState, out: &Path) {
    println!(
        "{what}: {} steps, {} episodes in {:.0} s ({}); weights in {}",
        s.step,
        s.episodes,
        s.train_s,
        s.stop_reason,
        out.display()
    );
}

pub fn train_meta(a: TrainMetaArgs) -> Result<()> {
    let s = pipeline::train_meta(&a.cfg.load()?, &a.out, a.resume)?;
    print_run("meta", &s, &a.out);
    Ok(())
}

pub fn finetune(a: FinetuneArgs) -> Result<()> {
    let tt = a.train_type;
    let Some(env) = &a.env else {
        return finetune_from_flights(&a);
    };
    let mut cfg = a.cfg.load()?;
    cfg.actions.variant = a.action_space;
    let out = a
        .out
        .unwrap_or_else(|| names::finetune_run(Path::new("runs"), env, a.action_space, tt));
    let threshold_from = a
        .threshold_from
        .or_else(|| pipeline::sibling_threshold(&out, env, a.action_space, tt));
    let args = pipeline::FinetuneArgs {
        meta: &a.meta,
        env,
        train_type: tt,
        out: &out,
        resume: a.resume,
        threshold_from: threshold_from.as_deref(),
    };
    let s = pipeline::finetune(&cfg, &args)?;
    print_run(&format!("{tt} on {env}"), &s, &out);
    Ok(())
}

fn finetune_from_flights(a: &FinetuneArgs) -> Result<()> {
    let tt = a.train_type;
    let checkpoint = if a.meta.is_dir() {
        policy_weights(&a.meta)
    } else {
        a.meta.clone()
    };
    let out = a.out.clone().unwrap_or_else(|| names::from_flights_run(tt));
    let s = fly::from_flights::finetune_from_flights(
        &a.cfg.load()?,
        &fly::from_flights::FromFlightsArgs {
            checkpoint: &checkpoint,
            flights: &a.from_flights,
            train_type: tt,
            iterations: a.iterations,
            out: &out,
        },
    )?;
    println!(
        "{tt} from {} flights: {} transitions ({} the operator's), {} iterations, loss {:?} -> {:?}; weights in {}",
        a.from_flights.len(),
        s.transitions,
        s.expert,
        a.iterations,
        s.first_loss,
        s.last_loss,
        s.weights.display()
    );
    Ok(())
}

pub fn eval_msf(a: EvalMsfArgs) -> Result<()> {
    let (Some(run), Some(env)) = (&a.run, &a.env) else {
        let (m, open) = fly::from_flights::real_msf(&a.flights)?;
        println!(
            "real-hallway MSF over {} flights: {:.2} m (std {:.2} m, {} crash-ended episodes; {open} cut short by a landing, not counted)",
            a.flights.len(),
            m.mean,
            m.std,
            m.distances.len()
        );
        return Ok(());
    };
    let cfg = a.cfg.load()?;
    let n = a.starts.unwrap_or(cfg.eval.starts);
    println!("{}", pipeline::MSF_HEADER);
    let name = run.display().to_string();
    let trained = pipeline::msf_of(&cfg, Some(run), env, n)?;
    println!("{}", pipeline::msf_line(&name, &trained));
    let random = pipeline::msf_of(&cfg, None, env, n)?;
    println!("{}", pipeline::msf_line("random", &random));
    if let Some(gif) = &a.record {
        let (model, _) = load_policy(&cfg, run)?;
        let (d, steps) = record_flight(&cfg, env, &model, 0, 2000, gif)?;
        println!("recorded {steps} steps ({d:.1} m) to {}", gif.display());
    }
    Ok(())
}

pub fn pipeline(a: PipelineArgs) -> Result<()> {
    print!(
        "{}",
        pipeline::pipeline(&a.cfg.load()?, &a.out, &a.env, a.resume)?
    );
    Ok(())
}

pub fn experiment(a: ExperimentArgs) -> Result<()> {
    let rows = match &a.rows {
        Some(r) => experiment::parse_rows(r)?,
        None => experiment::PAPER_ROWS
            .iter()
            .map(|(e, v)| (e.to_string(), *v))
            .collect(),
    };
    let cfg = a.cfg.load()?;
    if a.plan {
        print!("{}", job_graph::describe(&cfg, &a.out, &rows, &a.seeds));
        return Ok(());
    }
    if let Some(engine) = &a.submit {
        let out = std::path::absolute(&a.out).context("the output folder")?;
        manifest::write(&cfg, &out, &rows, &a.seeds)?;
        // Slurm runs this binary on the shared filesystem; a pod runs its image's `navrl`.
        let navrl = match engine.as_str() {
            "slurm" => std::env::current_exe().context("this binary's path")?,
            _ => "navrl".into(),
        };
        let cmd = submit::TaskCommand {
            navrl,
            out: &out,
            rows: &rows,
            seeds: &a.seeds,
        };
        if engine == "slurm" {
            for (stage, id) in submit::submit_slurm(&cfg, &cmd, &a.sbatch_args)? {
                println!("submitted stage {stage}: job {id}");
            }
            println!(
                "scripts and logs in {}; squeue shows them",
                out.join("slurm").display()
            );
        } else {
            for f in submit::write_k8s(&cfg, &cmd, &a.image, &a.volume_claim)? {
                println!("wrote {}", f.display());
            }
            println!("apply with: bash {}", out.join("k8s/apply.sh").display());
        }
        return Ok(());
    }
    if let Some(task) = &a.task {
        let stale = Duration::from_secs(a.claim_stale_s);
        println!(
            "{}",
            job_graph::run_task(&cfg, &a.out, &rows, &a.seeds, task, stale)?
        );
        return Ok(());
    }
    print!(
        "{}",
        experiment::experiment(&cfg, &a.out, &rows, &a.seeds, a.resume)?
    );
    Ok(())
}

pub fn report(a: ReportArgs) -> Result<()> {
    print!("{}", experiment::report_folder(&a.dir, a.window)?);
    Ok(())
}

pub fn profile(a: ProfileArgs) -> Result<()> {
    let table = profile::profile(&a.cfg.config, &a.cfg.overrides, a.iterations, &a.out)?;
    print!("{table}");
    println!(
        "\nwrote {}/profile.md, profile.csv and profile.png",
        a.out.display()
    );
    Ok(())
}

pub fn profile_case(a: ProfileCaseArgs) -> Result<()> {
    let cfg = a.cfg.load()?;
    let json = if a.onboard {
        serde_json::to_string(&profile::run_loop(&cfg, a.train_type, a.iterations)?)?
    } else {
        serde_json::to_string(&profile::run_case(
            &cfg,
            a.train_type,
            a.cached,
            a.iterations,
        )?)?
    };
    println!("{json}");
    Ok(())
}

pub fn fly(a: FlyArgs) -> Result<()> {
    if !a.tello {
        bail!("fly needs --tello (the simulator's flights are `navrl eval-msf`)");
    }
    let mut cfg = a.cfg.load()?;
    if let Some(d) = a.drone {
        cfg.fly.drone = d;
    }
    let s = fly::fly(
        &cfg,
        &fly::FlyArgs {
            checkpoint: &a.checkpoint,
            train_type: a.train_type,
            out: &a.out,
            max_steps: a.max_steps,
            episodes: a.episodes,
            keys: a.keys.as_deref(),
            inject_panic_at: a.inject_panic_at,
        },
    )?;
    println!(
        "{} steps; {} crashes; safe flights (m): {:?}; last episode {:.1} m (not crashed)",
        s.steps,
        s.flights_m.len(),
        s.flights_m,
        s.open_m
    );
    if let Some(m) = s.msf() {
        println!("mean safe flight: {m:.2} m");
    }
    if let Some(c) = &s.checkpoint {
        println!(
            "fine-tuned weights in {} ({} expert steps kept)",
            c.display(),
            s.expert_steps
        );
    }
    println!("flight log in {}", a.out.display());
    let landed = if s.landed {
        "landed"
    } else {
        "landing NOT confirmed"
    };
    match s.stop {
        StopReason::LinkLost(_) | StopReason::Failure(_) => {
            bail!("the flight ended by {} ({landed})", s.stop)
        }
        _ => println!("the flight ended by {} ({landed})", s.stop),
    }
    Ok(())
}

pub fn fake_tello(a: FakeTelloArgs) -> Result<()> {
    let Size(w, h) = a.video_size;
    let opts = FakeOptions {
        bind: ([127, 0, 0, 1], a.port).into(),
        video_to: Some(a.video_to),
        video_size: (w, h),
        video_fps: a.fps,
        drop_replies: a.drop,
        latency: Duration::from_millis(a.latency_ms),
        silent_after: a.silent_after,
        drop_commands: a.drop_commands,
        fade_after: a.fade_after,
        collision_reply: a.collision,
        hit_stops_motors: a.hit_stops_motors,
        battery: a.battery,
        drain_per_min: a.drain_per_min,
        realtime: !a.instant,
        ..FakeOptions::default()
    };
    fly::emulator::serve(&a.cfg.load()?, &a.env, a.start, a.state_to, opts)
}

pub fn drive(a: DriveArgs) -> Result<()> {
    let r = sim_tools::drive(
        &a.cfg.load()?,
        &a.at.env,
        a.at.start,
        &a.actions,
        a.out.as_deref(),
    )
    .context("drive failed")?;
    println!(
        "steps: {}  distance: {:.2} m  return: {:.3}",
        r.steps, r.distance_m, r.total_reward
    );
    match r.crash {
        Some(c) => println!("crashed: {c:?}"),
        None => println!("no crash"),
    }
    if let Some(p) = &a.out {
        println!("wrote {}", p.display());
    }
    Ok(())
}
