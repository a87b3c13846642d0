//! Simulator, renderer and environment behaviour, end to end through the public API.

use crate::common::mismatch;
use navrl::config::Config;

use std::sync::Arc;

use navrl::env::{Crash, Environment, SimEnvBuilder};
use navrl::render::{Camera, ColumnRenderer, Frame, Renderer, SceneId};
use navrl::sim::{parse_env, Collision, Drone, DronePose, Library, TextureSet, Vec3, World};

const CORRIDOR: &str = r#"name = "corridor"
role = "meta"
cell_m = 1.0
height_m = 3.0
texture_seed = 3
light = { ambient = 0.4, sun = [0.3, 0.2, 1.0], intensity = 0.6, tint = [1.0, 1.0, 1.0] }
map = '''
############
#..........#
#..........#
#..........#
############
'''
[[start]]
x = 1.5
y = 2.5
yaw_deg = 0.0
"#;

fn corridor() -> World {
    World::build(
        &parse_env("corridor.toml", CORRIDOR).unwrap(),
        &TextureSet::builtin().unwrap(),
    )
}

fn cfg_cpu() -> Config {
    Config::load("tiny", &["camera.renderer=cpu".into()]).unwrap()
}

#[test]
fn swept_moves_stop_at_the_wall_for_every_step_length() {
    let world = corridor();
    let drone = Drone {
        radius: 0.15,
        stuck_m: 0.02,
    };
    // The east wall's inner face is at x = 11; the sphere must stop 0.15 m before it.
    for step in [0.05f32, 0.4, 1.0, 3.0, 50.0] {
        let mut pose = DronePose {
            pos: Vec3::new(2.0, 2.5, 1.2),
            yaw: 0.0,
        };
        let mut hit = None;
        for _ in 0..2000 {
            let out = drone.step(&world, pose, 0.0, Vec3::new(step, 0.0, 0.0));
            pose = out.pose;
            if out.collision.is_some() {
                hit = out.collision;
                break;
            }
        }
        assert_eq!(hit, Some(Collision::Contact), "step {step}");
        assert!(
            pose.pos.x <= 11.0 - 0.15 + 1e-4 && pose.pos.x > 11.0 - 0.15 - 0.02,
            "step {step}: stopped at {}",
            pose.pos.x
        );
    }
}

#[test]
fn floor_ceiling_and_stuck_count_as_collisions() {
    let world = corridor();
    let drone = Drone {
        radius: 0.15,
        stuck_m: 0.02,
    };
    let p = DronePose {
        pos: Vec3::new(5.0, 2.5, 1.2),
        yaw: 0.0,
    };
    assert_eq!(
        drone
            .step(&world, p, 0.0, Vec3::new(0.0, 0.0, -5.0))
            .collision,
        Some(Collision::Contact)
    );
    assert_eq!(
        drone
            .step(&world, p, 0.0, Vec3::new(0.0, 0.0, 5.0))
            .collision,
        Some(Collision::Contact)
    );
    assert_eq!(
        drone
            .step(&world, p, 0.0, Vec3::new(0.01, 0.0, 0.0))
            .collision,
        Some(Collision::Stuck)
    );
    // A pure turn is no move, not stuck.
    assert_eq!(drone.step(&world, p, 1.0, Vec3::ZERO).collision, None);
    let free = drone.step(&world, p, 0.0, Vec3::new(0.4, 0.0, 0.0));
    assert_eq!(free.collision, None);
    assert!((free.horizontal_m - 0.4).abs() < 1e-6);
}

#[test]
fn flying_straight_at_a_wall_crashes() {
    let cfg = cfg_cpu();
    let lib = Library::load(&[] as &[&str]).unwrap();
    let mut env = SimEnvBuilder::new(&cfg, &lib, &["long"])
        .unwrap()
        .build()
        .unwrap();
    // Start 0 of "long" faces east along a 44 m hallway; straight ahead (12) must end in a crash.
    let start = env.starts()[0];
    env.place_drone(0, start).unwrap();
    let mut last = None;
    for _ in 0..400 {
        let s = env.step(&[12]).unwrap()[0];
        if s.done {
            last = Some(s);
            break;
        }
        assert!(s.reward > 0.0 && s.reward <= 1.0);
    }
    let s = last.expect("never crashed");
    assert_eq!(s.reward, -1.0);
    assert!(matches!(
        s.crash,
        Some(Crash::TooClose) | Some(Crash::Collision(_))
    ));
    assert!(
        s.episode_m > 5.0 && s.episode_m < 44.0,
        "flew {}",
        s.episode_m
    );
}

#[test]
fn same_seed_same_poses_and_frames() {
    let cfg = cfg_cpu();
    let lib = Library::load(&[] as &[&str]).unwrap();
    let run = |seed: u64| {
        let mut c = cfg.clone();
        c.seed = seed;
        let mut env = SimEnvBuilder::new(&c, &lib, &["condo"])
            .unwrap()
            .agents(2)
            .build()
            .unwrap();
        let mut trace = vec![];
        for t in 0..60 {
            env.step(&[(t * 7) % 25, (t * 3) % 25]).unwrap();
            trace.push((
                env.poses(),
                env.observation(0).to_vec(),
                env.observation(1).to_vec(),
            ));
        }
        trace
    };
    let a = run(5);
    assert!(a == run(5), "same seed must give the same poses and frames");
    assert!(a != run(6), "another seed must change the noise");
}

#[test]
fn vectorised_step_equals_k_single_steps() {
    vectorised_equals_singles(&cfg_cpu());
}

/// The sensor and the texture layouts of every drone draw from its own streams: with every
/// effect on, drone k of a K-drone env still sees exactly what a 1-drone env with
/// `agent_base = k` sees.
#[test]
fn vectorised_step_equals_k_single_steps_through_the_sensor() {
    let cfg = Config::load(
        "tiny",
        &[
            "camera.renderer=cpu".into(),
            "sensor.light=0.3".into(),
            "sensor.tint=0.1".into(),
            "sensor.exposure=0.3".into(),
            "sensor.blur=0.3".into(),
            "sensor.noise=4".into(),
            "sensor.h264_kbps=3000".into(),
            "sensor.stream_width=96".into(),
            "sensor.stream_height=72".into(),
            "library.texture_variants=3".into(),
        ],
    )
    .unwrap();
    vectorised_equals_singles(&cfg);
}

/// A drone left out of a step (a flight whose result is in) stays where it is, frame and
/// all, and the drones stepped beside it step exactly as in a full step of every drone.
#[test]
fn drones_left_out_of_a_step_hold_and_the_others_step_as_ever() {
    let cfg = Config::load(
        "tiny",
        &[
            "camera.renderer=cpu".into(),
            "sensor.noise=4".into(),
            "sensor.light=0.3".into(),
        ],
    )
    .unwrap();
    let lib = Library::load(&[] as &[&str]).unwrap();
    let build = || {
        SimEnvBuilder::new(&cfg, &lib, &["gt"])
            .unwrap()
            .agents(3)
            .build()
            .unwrap()
    };
    let (mut some, mut full) = (build(), build());
    let mut held: Option<(Vec<u8>, DronePose)> = None;
    for t in 0..40 {
        let actions: Vec<usize> = (0..3).map(|i| (t * 7 + i * 5) % 25).collect();
        let out = (10..30).contains(&t);
        let chosen: Vec<Option<usize>> = (0..3)
            .map(|i| (i != 1 || !out).then_some(actions[i]))
            .collect();
        let got = some.step_some(&chosen).unwrap();
        let want = full.step(&actions).unwrap();
        assert_eq!(got[1].is_none(), out, "step {t}");
        if out {
            let (frame, pose) =
                held.get_or_insert_with(|| (some.observation(1).to_vec(), some.poses()[1]));
            assert_eq!(
                some.observation(1),
                &frame[..],
                "held drone's frame, step {t}"
            );
            assert_eq!(some.poses()[1], *pose, "held drone's pose, step {t}");
        }
        for i in [0, 2] {
            assert_eq!(got[i], Some(want[i]), "drone {i} step {t}");
            assert_eq!(
                some.observation(i),
                full.observation(i),
                "drone {i} step {t}"
            );
        }
    }
}

/// A renderer that hides that it could draw view by view, so the env takes its batch path.
struct Batches(ColumnRenderer);

impl Renderer for Batches {
    fn add_scene(&mut self, world: Arc<World>) -> anyhow::Result<SceneId> {
        self.0.add_scene(world)
    }
    fn render(
        &mut self,
        scene: SceneId,
        poses: &[DronePose],
        out: &mut Vec<Frame>,
    ) -> anyhow::Result<()> {
        self.0.render(scene, poses, out)
    }
    fn camera(&self) -> Camera {
        self.0.camera()
    }
    fn name(&self) -> String {
        "batches".into()
    }
}

/// Drawn view by view (frame, reward and a reset's new frame in one pass over the drones,
/// spread over the cores) or in batches (wgpu's way: a batch, the rewards, a batch of resets),
/// a step is the same: rewards, crashes, poses and what the drones see through the sensor.
#[test]
fn a_step_drawn_view_by_view_is_the_step_drawn_in_batches() {
    let cfg = Config::load(
        "tiny",
        &[
            "camera.renderer=cpu".into(),
            "camera.width=48".into(),
            "camera.height=48".into(),
            "sensor.light=0.3".into(),
            "sensor.blur=0.3".into(),
            "sensor.noise=4".into(),
            "library.texture_variants=3".into(),
        ],
    )
    .unwrap();
    let k = 16;
    assert!(navrl::render::worth_parallel(k, 48 * 48));
    let lib = Library::load(&[] as &[&str]).unwrap();
    let tex = Arc::new(TextureSet::builtin().unwrap());
    let mut views = SimEnvBuilder::new(&cfg, &lib, &["gt"])
        .unwrap()
        .agents(k)
        .build()
        .unwrap();
    let batches = Box::new(Batches(ColumnRenderer::new(
        Camera::from_config(&cfg.camera),
        tex.clone(),
    )));
    let mut batch = SimEnvBuilder::new(&cfg, &lib, &["gt"])
        .unwrap()
        .agents(k)
        .renderer(batches, tex)
        .build()
        .unwrap();
    assert!(views.draws_view_by_view() && !batch.draws_view_by_view());
    let mut crashes = [0, 0];
    for t in 0..60 {
        let actions: Vec<usize> = (0..k).map(|i| (t * 5 + i * 11) % 25).collect();
        let (a, b) = (views.step(&actions).unwrap(), batch.step(&actions).unwrap());
        assert_eq!(a, b, "step {t}");
        assert_eq!(views.poses(), batch.poses(), "step {t}");
        for i in 0..k {
            assert!(
                views.observation(i) == batch.observation(i),
                "drone {i} step {t}"
            );
        }
        for s in &a {
            match s.crash {
                Some(Crash::TooClose) => crashes[0] += 1,
                Some(Crash::Collision(_)) => crashes[1] += 1,
                None => {}
            }
        }
    }
    assert!(
        crashes[0] > 0 && crashes[1] > 0,
        "both kinds of crash reset a drone: {crashes:?}"
    );
}

fn vectorised_equals_singles(cfg: &Config) {
    let cfg = cfg.clone();
    let lib = Library::load(&[] as &[&str]).unwrap();
    let k = 3;
    let mut vec_env = SimEnvBuilder::new(&cfg, &lib, &["gt"])
        .unwrap()
        .agents(k)
        .build()
        .unwrap();
    let mut singles: Vec<_> = (0..k)
        .map(|i| {
            SimEnvBuilder::new(&cfg, &lib, &["gt"])
                .unwrap()
                .agent_base(i)
                .build()
                .unwrap()
        })
        .collect();
    for t in 0..40 {
        let actions: Vec<usize> = (0..k).map(|i| (t * 5 + i * 11) % 25).collect();
        let v = vec_env.step(&actions).unwrap();
        for i in 0..k {
            let s = singles[i].step(&actions[i..=i]).unwrap()[0];
            assert_eq!(v[i], s, "drone {i} step {t}");
            assert_eq!(vec_env.observation(i), singles[i].observation(0));
        }
    }
}

#[test]
fn world_switching_resumes_where_it_was_left() {
    let cfg = cfg_cpu();
    let lib = Library::load(&[] as &[&str]).unwrap();
    let mut env = SimEnvBuilder::new(&cfg, &lib, &["long", "gt"])
        .unwrap()
        .build()
        .unwrap();
    for _ in 0..5 {
        env.step(&[12]).unwrap();
    }
    let left = env.poses();
    env.switch_world(1).unwrap();
    env.step(&[12]).unwrap();
    env.switch_world(0).unwrap();
    assert_eq!(env.poses(), left);
}

/// Fraction of pixels whose colours differ by more than `tol` in any channel.
#[test]
fn every_start_pose_is_safe_to_fly_from() {
    let cfg = cfg_cpu();
    let lib = Library::load(&[] as &[&str]).unwrap();
    let mut bad = vec![];
    for spec in &lib.envs {
        let mut env = SimEnvBuilder::new(&cfg, &lib, &[spec.name.as_str()])
            .unwrap()
            .build()
            .unwrap();
        for (k, start) in env.starts().to_vec().into_iter().enumerate() {
            env.place_drone(0, start).unwrap();
            let f = env.frame(0);
            let c = navrl::env::centre_depth(
                &f.depth,
                f.width as usize,
                f.height as usize,
                &cfg.reward,
                &mut vec![],
            );
            if c < 0.1 {
                bad.push(format!("{} start {k}: C = {c:.3}", spec.name));
            }
        }
    }
    assert!(bad.is_empty(), "{bad:#?}");
}

#[test]
fn training_episodes_reset_to_seeded_free_poses_that_are_never_msf_starts() {
    use navrl::eval::{add_training_starts, msf_starts};
    let cfg = Config::load(
        "tiny",
        &["camera.renderer=cpu".into(), "drone.train_starts=12".into()],
    )
    .unwrap();
    let lib = Library::load(&cfg.library.env_dirs).unwrap();
    let build = || {
        let mut env = SimEnvBuilder::new(&cfg, &lib, &["condo", "pyramid"])
            .unwrap()
            .build()
            .unwrap();
        add_training_starts(&mut env, &cfg, &["condo", "pyramid"]).unwrap();
        env
    };
    let mut env = build();
    let listed = lib.get("condo").unwrap().starts.len();
    assert_eq!(env.starts().len(), listed + 12);
    let pool = env.starts()[listed..].to_vec();
    let msf = msf_starts(&cfg, &lib, "condo", cfg.eval.starts).unwrap();
    assert!(pool.iter().all(|p| !msf.contains(p)));
    assert_eq!(build().starts(), env.starts(), "the pool follows the seed");
    env.switch_world(1).unwrap();
    assert_eq!(
        env.starts().len(),
        lib.get("pyramid").unwrap().starts.len() + 12
    );
    env.switch_world(0).unwrap();

    // Random flight: every reset lands on a pose of the pool, and the drawn ones are used.
    let mut resets = vec![];
    for t in 0..400 {
        let s = env.step(&[(t * 7) % env.num_actions()]).unwrap()[0];
        if s.done {
            resets.push(env.poses()[0]);
        }
    }
    assert!(resets.len() > 10, "only {} episodes ended", resets.len());
    assert!(resets.iter().all(|p| env.starts().contains(p)));
    assert!(resets.iter().any(|p| pool.contains(p)));
}

/// The sensor changes what the drones see, never what happens: the same steps with and
/// without it. With a stream size the renderer draws the stream's 4:3 frame (the observation
/// keeps the network's input size) and the reward reads its depth on the input's grid: the
/// same moves and crashes, rewards within a few hundredths (sub-pixel sampling).
#[test]
fn the_sensor_changes_frames_not_flights() {
    let lib = Library::load(&[] as &[&str]).unwrap();
    let clean = cfg_cpu();
    let mut sensed = clean.clone();
    sensed.sensor.light = 0.4;
    sensed.sensor.noise = 6.0;
    let mut streamed = sensed.clone();
    streamed.sensor.h264_kbps = 2000;
    streamed.sensor.stream_width = 96;
    streamed.sensor.stream_height = 72;
    let build = |c: &Config| {
        SimEnvBuilder::new(c, &lib, &["condo"])
            .unwrap()
            .agents(2)
            .build()
            .unwrap()
    };
    let (mut a, mut b, mut c) = (build(&clean), build(&sensed), build(&streamed));
    assert_eq!(c.frame(0).width, 96, "rendered at the stream's size");
    assert_eq!(a.frame_size(), c.frame_size());
    let (w, h) = c.frame_size();
    assert_eq!(c.observation(0).len(), (w * h * 3) as usize);
    let (mut differ, mut max_dr) = (0, 0.0f32);
    for t in 0..30 {
        let actions = [t % 25, (t * 7 + 3) % 25];
        let (sa, sb, sc) = (
            a.step(&actions).unwrap(),
            b.step(&actions).unwrap(),
            c.step(&actions).unwrap(),
        );
        assert_eq!(sa, sb, "step {t}");
        for (x, y) in sa.iter().zip(&sc) {
            assert_eq!(
                (x.distance_m, x.done, x.crash),
                (y.distance_m, y.done, y.crash)
            );
            max_dr = max_dr.max((x.reward - y.reward).abs());
        }
        differ += (mismatch(a.observation(0), b.observation(0), 8) > 0.05) as usize;
    }
    assert!(max_dr < 0.05, "rewards differ by up to {max_dr}");
    assert!(
        differ >= 25,
        "the sensor showed in only {differ} of 30 frames"
    );
}

/// `library.unseen_fraction` re-textures the test environments only.
#[test]
fn unseen_textures_can_be_forced_on_the_test_environments() {
    let lib = Library::load(&[] as &[&str]).unwrap();
    let mut unseen = cfg_cpu();
    unseen.library.unseen_fraction = Some(1.0);
    let first = |c: &Config, env: &str| {
        SimEnvBuilder::new(c, &lib, &[env])
            .unwrap()
            .build()
            .unwrap()
            .observation(0)
            .to_vec()
    };
    assert!(mismatch(&first(&cfg_cpu(), "condo"), &first(&unseen, "condo"), 8) > 0.1);
    assert_eq!(
        first(&cfg_cpu(), "gt"),
        first(&unseen, "gt"),
        "gt is a meta environment"
    );
}

/// Texture randomisation re-textures the meta worlds episode by episode without moving a drone.
#[test]
fn texture_variants_change_what_meta_drones_see_not_where_they_fly() {
    let lib = Library::load(&[] as &[&str]).unwrap();
    let plain = cfg_cpu();
    let mut varied = plain.clone();
    varied.library.texture_variants = 3;
    let build = |c: &Config| {
        SimEnvBuilder::new(c, &lib, &["gt"])
            .unwrap()
            .agents(2)
            .build()
            .unwrap()
    };
    let (mut a, mut b) = (build(&plain), build(&varied));
    let mut differ = 0;
    for t in 0..60 {
        let actions = [(t * 3) % 25, (t * 11 + 5) % 25];
        let (sa, sb) = (a.step(&actions).unwrap(), b.step(&actions).unwrap());
        for (x, y) in sa.iter().zip(&sb) {
            assert_eq!(
                (x.distance_m, x.done, x.crash),
                (y.distance_m, y.done, y.crash)
            );
        }
        for i in 0..2 {
            differ += (mismatch(a.observation(i), b.observation(i), 8) > 0.05) as usize;
        }
    }
    assert!(differ > 0, "no drone ever saw another texture layout");
    assert!(differ < 120, "some episodes keep the file's own textures");
}

/// Kept final views change nothing about the flights: the same steps, poses and frames as
/// without, for both kinds of renderer pass; every ended episode leaves its last view, and a
/// drone that collided is shown where it stopped, not at its next start.
#[test]
fn kept_final_views_leave_the_flights_as_they_were() {
    let lib = Library::load(&[] as &[&str]).unwrap();
    // The column renderer's pass view by view and wgpu's in batches (lavapipe serves here).
    let mut renderers = vec!["cpu"];
    if std::env::var_os("NAVRL_SKIP_GPU").is_none() {
        renderers.push("gpu");
    } else {
        crate::common::skip("NAVRL_SKIP_GPU is set: wgpu's pass");
    }
    for renderer in renderers {
        let cfg = Config::load("tiny", &[format!("camera.renderer={renderer}")]).unwrap();
        let build = |keep: bool| {
            SimEnvBuilder::new(&cfg, &lib, &["condo"])
                .unwrap()
                .agents(4)
                .keep_final(keep)
                .build()
                .unwrap()
        };
        let (mut plain, mut kept) = (build(false), build(true));
        let n = plain.num_actions();
        let (mut collisions, mut too_close) = (0, 0);
        for t in 0..300 {
            let actions: Vec<usize> = (0..4).map(|i| (7 * t + 3 * i) % n).collect();
            let before = kept.poses();
            let a = plain.step(&actions).unwrap();
            let b = kept.step(&actions).unwrap();
            assert_eq!(a, b, "{renderer} step {t}");
            assert_eq!(plain.poses(), kept.poses(), "{renderer} step {t}");
            for (i, s) in b.iter().enumerate() {
                assert_eq!(plain.observation(i), kept.observation(i));
                assert!(plain.final_view(i).is_none());
                let last = kept.final_view(i);
                assert_eq!(last.is_some(), s.done, "{renderer} step {t} drone {i}");
                let Some(last) = last else { continue };
                assert_eq!(last.observation.len(), kept.observation(i).len());
                assert_ne!(
                    last.observation,
                    kept.observation(i),
                    "the next start's view"
                );
                match s.crash {
                    Some(Crash::Collision(_)) => {
                        collisions += 1;
                        // Drawn where it stopped: its depth is what a view from there shows.
                        let min = last.depth.iter().cloned().fold(f32::INFINITY, f32::min);
                        assert!(min < 1.0, "a collided drone's view is close to something");
                        assert_ne!(before[i], kept.poses()[i]);
                    }
                    _ => too_close += 1,
                }
            }
        }
        assert!(
            collisions > 0 && too_close > 0,
            "{renderer}: {collisions} collisions and {too_close} views too close: both kinds of end must be seen"
        );
    }
}

/// A time limit's restart starts the drone's next episode from a start pose: no distance yet,
/// a listed start, and the next start's view.
#[test]
fn a_restarted_drone_begins_again_at_a_start() {
    let cfg = cfg_cpu();
    let lib = Library::load(&[] as &[&str]).unwrap();
    let mut env = SimEnvBuilder::new(&cfg, &lib, &["condo"])
        .unwrap()
        .agents(2)
        .build()
        .unwrap();
    for _ in 0..3 {
        env.step(&[0, 0]).unwrap();
    }
    env.restart_drone(1).unwrap();
    assert_eq!(env.episode_m(1), 0.0);
    assert!(env.starts().contains(&env.poses()[1]));
    assert!(env.restart_drone(2).is_err());
}
