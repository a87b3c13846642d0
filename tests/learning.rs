//! The learning core: freezing, caching, DDQN targets, checkpoints, and learning itself.

use burn::prelude::*;
use navrl::config::Config;
use navrl::env::{Environment, Step};
use navrl::model::{self, AlexNetDuel, TrainType};
use navrl::rl::{Learner, Trainer};

fn tiny(extra: &[&str]) -> Config {
    let o: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
    Config::load("tiny", &o).unwrap()
}

fn device() -> Device {
    model::device_for(navrl::model::Backend::Flex).unwrap()
}

fn params(m: &AlexNetDuel) -> Vec<(String, Vec<f32>)> {
    let mut out = vec![];
    let get = |p: &burn::module::Param<Tensor<2>>| p.val().into_data().try_to_vec::<f32>().unwrap();
    for (i, c) in m.convs.iter().enumerate() {
        out.push((
            format!("conv{i}"),
            c.weight.val().into_data().try_to_vec::<f32>().unwrap(),
        ));
    }
    for (l, (a, v)) in m.adv.iter().zip(&m.val).enumerate() {
        out.push((format!("fc{}_a", l + 6), get(&a.weight)));
        out.push((format!("fc{}_v", l + 6), get(&v.weight)));
    }
    out
}

#[test]
fn last2_freezes_everything_but_fc9_and_fc10_and_keeps_no_optimizer_state_for_it() {
    let cfg = tiny(&["rl.train_type=last2"]);
    let spec = cfg.net_spec().unwrap();
    let dev = device();
    let before = params(&AlexNetDuel::init(&spec, 1, &dev));
    let mut learner = Learner::new(
        AlexNetDuel::init(&spec, 1, &dev),
        spec.clone(),
        TrainType::Last(2),
        &cfg.rl,
        &dev,
    )
    .unwrap();
    let batch = learner.synthetic_batch(8, 2).unwrap();
    for _ in 0..5 {
        learner.train_step(&batch).unwrap();
    }
    let after = params(learner.model());
    for ((name, b), (_, a)) in before.iter().zip(&after) {
        let trainable = name.starts_with("fc9") || name.starts_with("fc10");
        if trainable {
            assert_ne!(a, b, "{name} must have trained");
        } else {
            assert_eq!(a, b, "{name} must be bit-identical");
        }
    }
    let e2e = {
        let mut l = Learner::new(
            AlexNetDuel::init(&spec, 1, &dev),
            spec.clone(),
            TrainType::E2e,
            &cfg.rl,
            &dev,
        )
        .unwrap();
        l.train_step(&l.synthetic_batch(8, 2).unwrap()).unwrap();
        l.optimizer_state_tensors().unwrap()
    };
    // fc9 and fc10 of two streams: 4 layers x (weight + bias).
    let last2 = learner.optimizer_state_tensors().unwrap();
    assert!(
        last2 < e2e,
        "last2 keeps {last2} optimizer tensors, e2e {e2e}"
    );
    assert_eq!(
        last2 * 30,
        e2e * 8,
        "e2e: 5 convs + 10 fc layers = 30 params; last2: 4 layers = 8"
    );
}

#[test]
fn cached_head_gives_the_same_q_values_as_the_full_forward() {
    let cfg = tiny(&[]);
    let spec = cfg.net_spec().unwrap();
    let dev = device();
    let net = AlexNetDuel::init(&spec, 3, &dev);
    let frames: Vec<Vec<u8>> = (0..4)
        .map(|k| {
            (0..3 * 36 * 36)
                .map(|i| ((i * 31 + k * 17) % 256) as u8)
                .collect()
        })
        .collect();
    let refs: Vec<&[u8]> = frames.iter().map(|f| f.as_slice()).collect();
    let x = model::frames_to_tensor(&refs, 36, 36, &dev);
    let full = net
        .forward(x.clone())
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    for cut in 0..5 {
        let q = net
            .head(net.trunk(x.clone(), cut), cut)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        for (a, b) in full.iter().zip(&q) {
            assert!((a - b).abs() < 1e-5, "cut {cut}: {a} vs {b}");
        }
    }
}

#[test]
fn double_dqn_targets_use_online_argmax_and_target_values() {
    let cfg = tiny(&["actions.kind=tello"]);
    let spec = cfg.net_spec().unwrap();
    let dev = device();
    let mut learner = Learner::new(
        AlexNetDuel::init(&spec, 4, &dev),
        spec.clone(),
        TrainType::E2e,
        &cfg.rl,
        &dev,
    )
    .unwrap();
    let batch = learner.synthetic_batch(6, 5).unwrap();
    // Make the online and target networks differ, then compute the targets by hand.
    learner.train_step(&batch).unwrap();
    let fb = 3 * 36 * 36;
    let next: Vec<&[u8]> = batch.next_states.chunks(fb).collect();
    let q_online = learner.evaluate(&next).unwrap().q;
    let target_net = AlexNetDuel::init(&spec, 4, &dev); // the target is still the initial copy
    let q_target = target_net
        .forward(model::frames_to_tensor(&next, 36, 36, &dev))
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    let y = learner.targets(&batch).unwrap();
    for i in 0..6 {
        let row = &q_online[i * 3..i * 3 + 3];
        let best = navrl::rl::argmax(row);
        let want = batch.rewards[i] + 0.99 * batch.not_done[i] * q_target[i * 3 + best];
        assert!((y[i] - want).abs() < 1e-5, "sample {i}: {} vs {want}", y[i]);
    }
    assert_eq!(y[0], batch.rewards[0], "terminal: the target is the reward");
}

#[test]
fn checkpoints_round_trip_and_mismatches_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = tiny(&[]);
    let spec = cfg.net_spec().unwrap();
    let dev = device();
    let net = AlexNetDuel::init(&spec, 9, &dev);
    let header = model::CheckpointHeader {
        preset: "tiny".into(),
        actions: 25,
        train_type: TrainType::Last(3),
        net: spec.clone(),
        step: 42,
    };
    let path = dir.path().join("w.safetensors");
    model::save(&net, &header, &path).unwrap();
    let (loaded, h) = model::load(&path, &spec, &dev).unwrap();
    assert_eq!(h, header);
    assert_eq!(params(&loaded), params(&net));

    let tello = tiny(&["actions.kind=tello"]).net_spec().unwrap();
    let e = model::load(&path, &tello, &dev).unwrap_err().to_string();
    assert!(e.contains("25 actions") && e.contains("3"), "{e}");
    let other = tiny(&["model.fc=[64, 32, 16, 16]"]).net_spec().unwrap();
    let e = model::load(&path, &other, &dev).unwrap_err().to_string();
    assert!(e.contains("does not match"), "{e}");
    std::fs::write(dir.path().join("bad.safetensors"), b"garbage!garbage").unwrap();
    let e = format!(
        "{:#}",
        model::load(&dir.path().join("bad.safetensors"), &spec, &dev).unwrap_err()
    );
    assert!(
        e.contains("not a safetensors") || e.contains("truncated") || e.contains("corrupt"),
        "{e}"
    );
    let e = format!(
        "{:#}",
        model::load(&dir.path().join("missing.safetensors"), &spec, &dev).unwrap_err()
    );
    assert!(e.contains("cannot open"), "{e}");

    // Conv weights from another file: only convolutions change.
    let mut fresh = AlexNetDuel::init(&spec, 1, &dev);
    let n = model::load_conv_weights(&mut fresh, &path).unwrap();
    assert_eq!(n, 10);
    let (p_new, p_src, p_init) = (
        params(&fresh),
        params(&net),
        params(&AlexNetDuel::init(&spec, 1, &dev)),
    );
    assert_eq!(p_new[0], p_src[0]);
    assert_eq!(p_new[6], p_init[6]);
}

/// A chain of 6 cells seen as an image (a bright bar at the drone's cell). Action 0 goes left,
/// 1 right, 2 stays. Reaching the right end pays 1 and ends the episode, the left end -1.
/// Optimal: always right, with Q*(s, right) = gamma^(4 - s) for s = 1..4.
struct Chain {
    pos: usize,
    frame: Vec<u8>,
    start: usize,
}

impl Chain {
    fn new() -> Self {
        let mut c = Chain {
            pos: 2,
            frame: vec![0; 3 * 36 * 36],
            start: 0,
        };
        c.draw();
        c
    }
    fn draw(&mut self) {
        self.frame.fill(20);
        for y in 0..36 {
            for x in self.pos * 6..self.pos * 6 + 6 {
                self.frame[(y * 36 + x) * 3..(y * 36 + x) * 3 + 3]
                    .copy_from_slice(&[250, 250, 250]);
            }
        }
    }
}

impl Environment for Chain {
    fn num_envs(&self) -> usize {
        1
    }
    fn num_actions(&self) -> usize {
        3
    }
    fn frame_size(&self) -> (u32, u32) {
        (36, 36)
    }
    fn observation(&self, _: usize) -> &[u8] {
        &self.frame
    }
    fn step(&mut self, actions: &[usize]) -> anyhow::Result<Vec<Step>> {
        match actions[0] {
            0 => self.pos -= 1,
            1 => self.pos += 1,
            _ => {}
        }
        let (reward, done) = match self.pos {
            5 => (1.0, true),
            0 => (-1.0, true),
            _ => (0.0, false),
        };
        if done {
            self.start = self.start % 4 + 1;
            self.pos = self.start;
        }
        self.draw();
        Ok(vec![Step {
            reward,
            done,
            crash: None,
            distance_m: 0.0,
            episode_m: 0.0,
        }])
    }
}

#[test]
fn ddqn_with_per_learns_the_optimal_policy_of_an_image_chain() {
    let cfg = tiny(&[
        "actions.kind=tello",
        "rl.wait_before_train=100",
        "rl.epsilon_saturation=600",
        "rl.target_every=100",
        "rl.lr=0.003",
    ]);
    let spec = cfg.net_spec().unwrap();
    let dev = device();
    let mut env = Chain::new();
    let learner = Learner::new(
        AlexNetDuel::init(&spec, 11, &dev),
        spec,
        TrainType::E2e,
        &cfg.rl,
        &dev,
    )
    .unwrap();
    let mut trainer = Trainer::new(learner, &cfg.rl, &env, 11).unwrap();
    let mut solved_at = None;
    for step in 0..2500 {
        trainer.step(&mut env).unwrap();
        if step % 100 == 99 {
            let frames: Vec<Vec<u8>> = (1..5)
                .map(|p| {
                    let mut c = Chain::new();
                    c.pos = p;
                    c.draw();
                    c.frame
                })
                .collect();
            let refs: Vec<&[u8]> = frames.iter().map(|f| f.as_slice()).collect();
            let q = trainer.learner.evaluate(&refs).unwrap().q;
            let greedy_right = (0..4).all(|s| navrl::rl::argmax(&q[s * 3..s * 3 + 3]) == 1);
            let values_close =
                (0..4).all(|s| (q[s * 3 + 1] - 0.99f32.powi(3 - s as i32)).abs() < 0.15);
            if greedy_right && values_close {
                solved_at = Some(step + 1);
                break;
            }
        }
    }
    let at = solved_at.expect("DDQN+PER did not learn the chain within 2500 steps");
    eprintln!("chain solved after {at} steps");
}

#[test]
fn the_auxiliary_depth_loss_trains_the_convolutions_and_stays_out_of_the_network() {
    let cfg = tiny(&[]);
    let spec = cfg.net_spec().unwrap();
    let dev = device();
    let learner = |tt| {
        Learner::new(
            AlexNetDuel::init(&spec, 6, &dev),
            spec.clone(),
            tt,
            &cfg.rl,
            &dev,
        )
        .unwrap()
    };
    let mut aux = learner(TrainType::E2e).with_aux_depth(3, 1.0, 7).unwrap();
    assert_eq!(aux.aux_grid(), Some(3));
    let batch = aux.synthetic_batch(8, 3).unwrap();
    assert_eq!(batch.aux.len(), 8 * 9, "a 3x3 depth map per state");
    let first = aux.train_step(&batch).unwrap().aux_loss.unwrap();
    let mut last = first;
    for _ in 0..40 {
        last = aux.train_step(&batch).unwrap().aux_loss.unwrap();
    }
    assert!(
        last < 0.5 * first,
        "the depth head fits its targets: {first} -> {last}"
    );

    // The same Q-steps without the depth loss train the convolutions differently.
    let mut plain = learner(TrainType::E2e);
    let mut no_aux = batch.clone();
    no_aux.aux.clear();
    for _ in 0..41 {
        assert_eq!(plain.train_step(&no_aux).unwrap().aux_loss, None);
    }
    let (p, a) = (params(plain.model()), params(aux.model()));
    assert_ne!(p[0], a[0], "the depth loss reaches conv1");
    assert_eq!(
        p.len(),
        a.len(),
        "the depth head is not part of the network"
    );

    match learner(TrainType::Last(2)).with_aux_depth(3, 1.0, 7) {
        Ok(_) => panic!("a lastK learner must refuse the depth loss"),
        Err(e) => assert!(e.to_string().contains("frozen"), "{e}"),
    }
}

#[test]
fn overlapped_training_keeps_the_step_ratio_and_a_seed_fixes_the_run() {
    const STEPS: u64 = 240;
    let run = |overlap: bool| {
        let cfg = tiny(&[
            "actions.kind=tello",
            "rl.wait_before_train=40",
            "rl.target_every=50",
            "rl.train_every=2",
            &format!("rl.overlap={overlap}"),
        ]);
        let spec = cfg.net_spec().unwrap();
        let dev = device();
        let mut env = Chain::new();
        let learner = Learner::new(
            AlexNetDuel::init(&spec, 5, &dev),
            spec,
            TrainType::E2e,
            &cfg.rl,
            &dev,
        )
        .unwrap();
        let mut trainer = Trainer::new(learner, &cfg.rl, &env, 5).unwrap();
        let (mut reports, mut seen_in_flight) = (0, false);
        for _ in 0..STEPS {
            let r = trainer.step(&mut env).unwrap();
            reports += r.loss.is_some() as u64;
            seen_in_flight |= trainer.learner.in_flight();
        }
        trainer.settle().unwrap();
        assert!(!trainer.learner.in_flight());
        let updates = trainer.learner.updates;
        (
            updates,
            reports,
            seen_in_flight,
            params(trainer.learner.model()),
        )
    };
    let (serial, serial_reports, serial_bg, _) = run(false);
    let (a, a_reports, a_bg, wa) = run(true);
    let (b, _, _, wb) = run(true);
    assert!(
        !serial_bg,
        "the serial learner never trains in the background"
    );
    assert!(a_bg, "overlap must train in the background");
    assert!(serial > 50, "only {serial} updates in {STEPS} steps");
    assert_eq!(a, serial, "overlap changes the number of training steps");
    assert_eq!(b, a);
    // The overlapped loop reports each step one turn late: the last is reported by settle.
    assert_eq!(a_reports + 1, serial_reports);
    assert!(wa == wb, "two overlapped runs with one seed differ");
}
