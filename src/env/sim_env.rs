//! The simulator as an RL environment: K drones in one of several worlds, rendered together.
//!
//! Every world keeps its own drones, so switching worlds (Algorithm 1: every m steps) saves the
//! current drones where they are and resumes the next world's drones where they were left.
//! With `[sensor]` on, the drones see their frames through [`Sensor`] (rendered at the
//! stream's size when it has one); the reward still reads the renderer's depth.

use std::sync::Arc;

use anyhow::{bail, Context, Result};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::actions::ActionSpace;
use super::config::{EnvConfig, RewardConfig};
use super::depth_grid::depth_grid;
use super::reward::{centre_depth, depth_reward};
use super::sensor::{resample_nearest, Sensor};
use super::views::{append_depth_on_grid, depth_on_grid, FinalView};
use super::{Crash, Environment, Step};
use crate::parallel::spread;
use crate::render::{make_renderer, worth_parallel, Frame, Renderer, SceneId};
use crate::sim::{Drone, DronePose, EnvSpec, Library, TextureSet, Vec3, World};
use crate::sim::{Inside, Role};

#[derive(Debug, Clone)]
struct Agent {
    pose: DronePose,
    episode_m: f32,
    rng: StdRng,
    /// Which of the world's texture layouts this episode sees, drawn from its own stream (so
    /// texture randomisation never changes where a drone flies).
    variant: usize,
    texture_rng: StdRng,
}

impl Agent {
    /// Starts an episode at one of `starts`, drawn from the drone's own stream.
    fn restart(&mut self, starts: &[DronePose], layouts: usize) {
        self.pose = starts[self.rng.random_range(0..starts.len())];
        self.episode_m = 0.0;
        self.new_layout(layouts);
    }

    /// Draws the texture layout this episode sees.
    fn new_layout(&mut self, layouts: usize) {
        self.variant = self.texture_rng.random_range(0..layouts);
    }
}

struct Place {
    world: Arc<World>,
    /// The world as its file textures it, then `library.texture_variants` re-drawn layouts
    /// (meta worlds only; the same geometry and colliders).
    scenes: Vec<SceneId>,
    /// The poses an ended episode resets to: the listed starts, plus any added ones.
    starts: Vec<DronePose>,
    /// Centres of the plan's free cells at flight altitude (where extra start poses are drawn).
    free: Vec<Vec3>,
    agents: Vec<Agent>,
}

pub struct SimEnv {
    places: Vec<Place>,
    current: usize,
    renderer: Box<dyn Renderer>,
    frames: Vec<Frame>,
    spare: Vec<Frame>,
    /// Frames a smaller batch left over, kept with their buffers for the next larger one (a
    /// renderer truncates `spare` to its batch, and a frame made anew costs a page-faulting
    /// allocation per step).
    reserve: Vec<Frame>,
    actions: ActionSpace,
    reward: RewardConfig,
    drone: Drone,
    scratch: Vec<f32>,
    /// Per drone: what its reward reads with (a depth image on the input grid when the
    /// sensor renders at stream size, and the centre window), and the C it found.
    readers: Vec<RewardReader>,
    /// The network's input size (the renderer's, unless the sensor resizes).
    input: (u32, u32),
    sensor: Option<Sensor>,
    /// What each drone sees through the sensor.
    seen: Vec<Vec<u8>>,
    /// Whether a crashed drone's last view is kept (see [`SimEnvBuilder::keep_final`]).
    keep_final: bool,
    /// Per drone, the last view of the episode it ended in the latest step, and whether it
    /// ended one (the buffers are kept, so a crash's view costs no allocation).
    finals: Vec<FinalView>,
    ended: Vec<bool>,
}

#[derive(Default)]
struct RewardReader {
    depth_in: Vec<f32>,
    window: Vec<f32>,
    c: f32,
    /// Whether the frame read ended the episode, and (drawn view by view) the next
    /// episode's first frame, kept apart until the sensor has seen the last one.
    ended: bool,
    next: Frame,
}

impl RewardReader {
    /// C of a frame the renderer drew, read on the network's grid whatever size the sensor
    /// renders at.
    fn read(&mut self, frame: &Frame, input: (u32, u32), reward: &RewardConfig) {
        let (w, h) = input;
        let depth = if (frame.width, frame.height) == input {
            &frame.depth
        } else {
            resample_nearest(
                &frame.depth,
                (frame.width, frame.height),
                input,
                &mut self.depth_in,
            );
            &self.depth_in
        };
        self.c = centre_depth(depth, w as usize, h as usize, reward, &mut self.window);
    }
}

/// Which drones a step moved, which it reset before drawing (collided), and which collided
/// but are drawn where they stopped before their reset (kept final views).
#[derive(Clone, Copy)]
struct Drones<'a> {
    flying: &'a [bool],
    collided: &'a [bool],
    stopped: &'a [bool],
}

/// Keeps the texture draws apart from the action noise of the same drone.
const TEXTURE_STREAM: u64 = 0x7E57_0000_7E57_0000;

/// Drone `k`'s own noise stream under a seed: drones never share draws.
fn drone_rng(seed: u64, k: usize) -> StdRng {
    StdRng::seed_from_u64(seed ^ (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// Options for [`SimEnv`]; `agent_base` offsets the drones' seeds, so drone k of a K-drone env
/// and a 1-drone env with `agent_base = k` fly identically.
pub struct SimEnvBuilder<'a> {
    pub cfg: EnvConfig<'a>,
    pub envs: Vec<&'a EnvSpec>,
    pub agents: usize,
    pub agent_base: usize,
    pub renderer: Option<Box<dyn Renderer>>,
    pub textures: Option<Arc<TextureSet>>,
    pub keep_final: bool,
}

impl<'a> SimEnvBuilder<'a> {
    pub fn new(
        cfg: impl Into<EnvConfig<'a>>,
        library: &'a Library,
        names: &[&str],
    ) -> Result<Self> {
        let envs = names
            .iter()
            .map(|n| library.get(n))
            .collect::<Result<Vec<_>>>()?;
        Ok(SimEnvBuilder {
            cfg: cfg.into(),
            envs,
            agents: 1,
            agent_base: 0,
            renderer: None,
            textures: None,
            keep_final: false,
        })
    }

    pub fn agents(mut self, k: usize) -> Self {
        self.agents = k;
        self
    }

    pub fn agent_base(mut self, base: usize) -> Self {
        self.agent_base = base;
        self
    }

    /// Keeps the last view of every episode that ends ([`SimEnv::final_view`]): a drone that
    /// collides is then drawn where it stopped before it is reset, one more view per collision.
    /// Where the drones fly, and every reward and end, stay the same; with an active sensor its
    /// noise stream moves on by that view.
    pub fn keep_final(mut self, keep: bool) -> Self {
        self.keep_final = keep;
        self
    }

    pub fn renderer(mut self, r: Box<dyn Renderer>, textures: Arc<TextureSet>) -> Self {
        self.renderer = Some(r);
        self.textures = Some(textures);
        self
    }

    pub fn build(self) -> Result<SimEnv> {
        if self.envs.is_empty() || self.agents == 0 {
            bail!("a SimEnv needs at least one environment and one drone");
        }
        let textures = match self.textures {
            Some(t) => t,
            None => Arc::new(TextureSet::builtin()?),
        };
        let cfg = self.cfg;
        let input = (cfg.camera.width, cfg.camera.height);
        let mut renderer = match self.renderer {
            Some(r) => r,
            None => {
                let (width, height) = cfg.sensor.render_size(input);
                let camera = crate::render::CameraConfig {
                    width,
                    height,
                    ..cfg.camera.clone()
                };
                make_renderer(&camera, textures.clone())?
            }
        };
        let rendered = (renderer.camera().width, renderer.camera().height);
        let sensor = if cfg.sensor.active() || rendered != input {
            let s = Sensor::new(
                cfg.sensor,
                cfg.seed,
                self.agent_base,
                self.agents,
                rendered,
                input,
            )?;
            Some(s)
        } else {
            None
        };
        let mut places = Vec::with_capacity(self.envs.len());
        for (w, spec) in self.envs.iter().enumerate() {
            let world = match cfg.library.unseen_fraction {
                // Test environments only: meta environments never see the unseen textures.
                Some(f) if spec.role == Role::Test => {
                    let mut spec = (*spec).clone();
                    spec.unseen_fraction = f;
                    Arc::new(World::build(&spec, &textures))
                }
                _ => Arc::new(World::build(spec, &textures)),
            };
            let mut scenes = vec![renderer.add_scene(world.clone())?];
            if spec.role == Role::Meta {
                for v in 1..=cfg.library.texture_variants {
                    let mut variant = (*spec).clone();
                    variant.texture_seed = spec.texture_seed
                        ^ cfg.seed.rotate_left(17)
                        ^ (v as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
                    scenes.push(renderer.add_scene(Arc::new(World::build(&variant, &textures)))?);
                }
            }
            let starts: Vec<DronePose> = spec
                .starts
                .iter()
                .map(|s| DronePose {
                    pos: Vec3::new(s.x, s.y, s.z.unwrap_or(cfg.drone.altitude_m)),
                    yaw: s.yaw_deg.to_radians(),
                })
                .collect();
            let agents = (0..self.agents)
                .map(|k| {
                    let world_seed = cfg.seed ^ ((w as u64 + 1) << 40);
                    let mut rng = drone_rng(world_seed, self.agent_base + k);
                    let pose = starts[rng.random_range(0..starts.len())];
                    let mut texture_rng =
                        drone_rng(world_seed ^ TEXTURE_STREAM, self.agent_base + k);
                    Agent {
                        pose,
                        episode_m: 0.0,
                        rng,
                        variant: texture_rng.random_range(0..scenes.len()),
                        texture_rng,
                    }
                })
                .collect();
            let free = spec
                .free_cell_centres()
                .map(|(x, y)| Vec3::new(x, y, cfg.drone.altitude_m))
                .filter(|&p| spec.inside == Inside::Map || world.encloses(p))
                .collect();
            places.push(Place {
                world,
                scenes,
                starts,
                free,
                agents,
            });
        }
        let mut env = SimEnv {
            places,
            current: 0,
            renderer,
            frames: (0..self.agents)
                .map(|_| Frame {
                    width: 0,
                    height: 0,
                    rgb: vec![],
                    depth: vec![],
                })
                .collect(),
            spare: vec![],
            reserve: vec![],
            actions: ActionSpace::from_config(cfg.actions, cfg.camera),
            reward: cfg.reward.clone(),
            drone: Drone {
                radius: cfg.drone.radius_m,
                stuck_m: cfg.drone.stuck_m,
            },
            scratch: vec![],
            readers: vec![],
            input,
            sensor,
            seen: vec![vec![]; self.agents],
            keep_final: self.keep_final,
            finals: vec![FinalView::default(); self.agents],
            ended: vec![false; self.agents],
        };
        env.render_current()?;
        Ok(env)
    }
}

impl SimEnv {
    fn place(&self) -> &Place {
        &self.places[self.current]
    }

    fn render_current(&mut self) -> Result<()> {
        let all: Vec<usize> = (0..self.place().agents.len()).collect();
        self.render_drones(&all)
    }

    /// Renders drones `which` of the current world into their frames, one batch per texture
    /// layout they see, and passes them through the sensor.
    fn render_drones(&mut self, which: &[usize]) -> Result<()> {
        let p = &self.places[self.current];
        for (v, &scene) in p.scenes.iter().enumerate() {
            let group: Vec<usize> = which
                .iter()
                .copied()
                .filter(|&i| p.agents[i].variant == v)
                .collect();
            if group.is_empty() {
                continue;
            }
            let poses: Vec<DronePose> = group.iter().map(|&i| p.agents[i].pose).collect();
            while self.spare.len() > poses.len() {
                self.reserve.extend(self.spare.pop());
            }
            while self.spare.len() < poses.len() {
                let Some(f) = self.reserve.pop() else { break };
                self.spare.push(f);
            }
            self.renderer.render(scene, &poses, &mut self.spare)?;
            for (j, &i) in group.iter().enumerate() {
                std::mem::swap(&mut self.frames[i], &mut self.spare[j]);
            }
        }
        self.sense(which.iter().copied())
    }

    /// Drones `which` see their new frames through the sensor.
    fn sense(&mut self, which: impl IntoIterator<Item = usize>) -> Result<()> {
        if let Some(s) = self.sensor.as_mut() {
            for i in which {
                s.observe(i, &self.frames[i].rgb, &mut self.seen[i])?;
            }
        }
        Ok(())
    }

    /// Drone `i` starts an episode: new sensor settings and texture layout.
    fn new_episode(&mut self, i: usize) {
        self.new_lens(i);
        let p = &mut self.places[self.current];
        p.agents[i].new_layout(p.scenes.len());
    }

    fn new_lens(&mut self, i: usize) {
        if let Some(s) = self.sensor.as_mut() {
            s.new_episode(i);
        }
    }

    pub fn world_count(&self) -> usize {
        self.places.len()
    }

    pub fn current_world(&self) -> usize {
        self.current
    }

    pub fn world(&self) -> &World {
        &self.place().world
    }

    pub fn renderer_name(&self) -> String {
        self.renderer.name()
    }

    /// Whether a step draws view by view (a CPU renderer) rather than in batches (wgpu).
    pub fn draws_view_by_view(&self) -> bool {
        self.renderer.views().is_some()
    }

    pub fn action_space(&self) -> &ActionSpace {
        &self.actions
    }

    pub fn starts(&self) -> &[DronePose] {
        &self.place().starts
    }

    /// Leaves the current world's drones where they are and resumes those of world `w`.
    pub fn switch_world(&mut self, w: usize) -> Result<()> {
        if w >= self.places.len() {
            bail!("world {w} out of range (have {})", self.places.len());
        }
        if w != self.current {
            self.current = w;
            self.render_current()?;
        }
        Ok(())
    }

    pub fn poses(&self) -> Vec<DronePose> {
        self.place().agents.iter().map(|a| a.pose).collect()
    }

    pub fn frame(&self, i: usize) -> &Frame {
        &self.frames[i]
    }

    pub fn episode_m(&self, i: usize) -> f32 {
        self.place().agents[i].episode_m
    }

    /// Puts drone `i` at a pose and starts a new episode there (evaluation from fixed starts).
    pub fn place_drone(&mut self, i: usize, pose: DronePose) -> Result<()> {
        let a = &mut self.places[self.current].agents[i];
        a.pose = pose;
        a.episode_m = 0.0;
        self.new_episode(i);
        self.render_current()
    }

    /// Puts every drone at its pose and starts new episodes (one pose per drone).
    pub fn place_drones(&mut self, poses: &[DronePose]) -> Result<()> {
        let agents = &mut self.places[self.current].agents;
        if poses.len() != agents.len() {
            bail!("{} poses for {} drones", poses.len(), agents.len());
        }
        for (a, p) in agents.iter_mut().zip(poses) {
            a.pose = *p;
            a.episode_m = 0.0;
        }
        for i in 0..poses.len() {
            self.new_episode(i);
        }
        self.render_current()
    }

    /// Restarts the action noise of the current world's drones from `seed`, so flights that
    /// are repeated (a probe of successive weights) draw the same noise.
    pub fn reseed_drones(&mut self, seed: u64) {
        for (k, a) in self.places[self.current].agents.iter_mut().enumerate() {
            a.rng = drone_rng(seed, k);
        }
    }

    /// Draws `n` start poses in the current world from `seed`: centred in a free cell, facing
    /// along one of the plan's axes, clear of every wall and with room ahead (C >= 0.1, so
    /// the first step is not a crash), none of them in `exclude`. The same seed gives the
    /// same poses; no drone moves.
    pub fn sample_free_poses(
        &mut self,
        n: usize,
        seed: u64,
        exclude: &[DronePose],
    ) -> Result<Vec<DronePose>> {
        let mut poses: Vec<DronePose> = Vec::with_capacity(n);
        if n == 0 {
            return Ok(poses);
        }
        let (w, h) = (self.renderer.camera().width, self.renderer.camera().height);
        let SimEnv {
            places,
            current,
            renderer,
            reward,
            drone,
            scratch,
            ..
        } = self;
        let p = &places[*current];
        if p.free.is_empty() {
            return Err(TooFewStarts(format!(
                "{} has no free cell to draw start poses from",
                p.world.name
            ))
            .into());
        }
        let mut rng = StdRng::seed_from_u64(seed);
        let mut frame = vec![];
        for _ in 0..(n * 50).max(5000) {
            if poses.len() == n {
                return Ok(poses);
            }
            let pose = DronePose {
                pos: p.free[rng.random_range(0..p.free.len())],
                yaw: rng.random_range(0..4) as f32 * std::f32::consts::FRAC_PI_2,
            };
            if exclude.contains(&pose)
                || poses.contains(&pose)
                || drone.overlaps(&p.world, pose.pos)
            {
                continue;
            }
            renderer.render(p.scenes[0], &[pose], &mut frame)?;
            let c = centre_depth(&frame[0].depth, w as usize, h as usize, reward, scratch);
            if c >= 0.1 {
                poses.push(pose);
            }
        }
        Err(TooFewStarts(format!(
            "could not find {n} safe start poses in {} ({} found)",
            p.world.name,
            poses.len()
        ))
        .into())
    }

    /// Adds poses to the current world's reset pool: an ended episode restarts at one of the
    /// listed starts or of these, drawn uniformly.
    pub fn add_starts(&mut self, poses: &[DronePose]) {
        self.places[self.current].starts.extend_from_slice(poses);
    }

    /// Drone `i`'s last view of the episode it ended in the latest step (only with
    /// [`SimEnvBuilder::keep_final`]); None when it did not end one.
    pub fn final_view(&self, i: usize) -> Option<&FinalView> {
        self.finals.get(i).filter(|_| self.ended[i])
    }

    /// Drone `i`'s planar depth in metres on the observation's grid, written into `out`.
    pub fn depth_into(&self, i: usize, out: &mut Vec<f32>) {
        depth_on_grid(&self.frames[i], self.input, out);
    }

    /// [`depth_into`](Self::depth_into) appended to `out`.
    pub fn append_depth(&self, i: usize, out: &mut Vec<f32>) {
        append_depth_on_grid(&self.frames[i], self.input, out);
    }

    /// Ends drone `i`'s episode where it is (a time limit) and starts the next one from a
    /// start pose drawn from its own stream, as a crash would.
    pub fn restart_drone(&mut self, i: usize) -> Result<()> {
        if i >= self.num_envs() {
            bail!("drone {i} out of range (have {})", self.num_envs());
        }
        self.reset_agent(i);
        self.render_drones(&[i])
    }

    fn keep_final_view(&mut self, i: usize) {
        if self.keep_final {
            let mut view = std::mem::take(&mut self.finals[i]);
            self.depth_into(i, &mut view.depth);
            view.observation.clear();
            view.observation.extend_from_slice(self.observation(i));
            self.finals[i] = view;
            self.ended[i] = true;
        }
    }

    /// Steps the drones given an action and leaves the others as they are: not moved, not
    /// rendered, their draws untouched. A drone's step depends on its own state and draws
    /// alone, so each stepped drone's is the one a full step gives it; flights use this to
    /// stop paying for drones whose result is in.
    pub fn step_some(&mut self, actions: &[Option<usize>]) -> Result<Vec<Option<Step>>> {
        let k = self.num_envs();
        if actions.len() != k {
            bail!("got {} actions for {k} drones", actions.len());
        }
        if let Some(bad) = actions.iter().flatten().find(|&&a| a >= self.actions.len()) {
            bail!(
                "action {bad} out of range (the action space has {})",
                self.actions.len()
            );
        }
        // A drone that collided ends its episode whatever its camera sees: reset it before
        // rendering, so the batch already holds its new episode's first frame. Only crashes
        // the depth image reveals (C below the threshold) need a second, smaller render.
        let mut steps = Vec::with_capacity(k);
        let mut collided = vec![false; k];
        // Kept final views: a collided drone is drawn where it stopped, then reset.
        let mut stopped = vec![false; k];
        self.ended.fill(false);
        let flying: Vec<bool> = actions.iter().map(Option::is_some).collect();
        for (i, &a) in actions.iter().enumerate() {
            let Some(a) = a else {
                steps.push(None);
                continue;
            };
            let place = &mut self.places[self.current];
            let agent = &mut place.agents[i];
            let m = self.actions.motion(a, &mut agent.rng);
            let yaw = agent.pose.yaw + m.yaw_delta;
            let delta = Vec3::new(
                yaw.cos() * m.horizontal_m,
                yaw.sin() * m.horizontal_m,
                m.vertical_m,
            );
            let out = self.drone.step(&place.world, agent.pose, yaw, delta);
            agent.pose = out.pose;
            agent.episode_m += out.horizontal_m;
            let crash = out.collision.map(Crash::Collision);
            steps.push(Some(Step {
                reward: -1.0,
                done: crash.is_some(),
                crash,
                distance_m: out.horizontal_m,
                episode_m: agent.episode_m,
            }));
            if crash.is_some() && self.keep_final {
                stopped[i] = true;
            } else if crash.is_some() {
                collided[i] = true;
                self.reset_agent(i);
            }
        }
        self.readers.resize_with(k, RewardReader::default);
        let drones = Drones {
            flying: &flying,
            collided: &collided,
            stopped: &stopped,
        };
        if self.draws_view_by_view() {
            self.view_pass(drones)?;
        } else {
            self.batch_pass(drones)?;
        }
        for (i, step) in steps.iter_mut().enumerate() {
            let Some(step) = step.as_mut().filter(|s| s.crash.is_none()) else {
                continue;
            };
            let (reward, too_close) = depth_reward(self.readers[i].c, &self.reward);
            step.reward = reward;
            if too_close {
                step.done = true;
                step.crash = Some(Crash::TooClose);
            }
        }
        Ok(steps)
    }

    fn reset_agent(&mut self, i: usize) {
        let p = &mut self.places[self.current];
        p.agents[i].restart(&p.starts, p.scenes.len());
        self.new_lens(i);
    }

    /// Renders the stepped drones and reads their rewards through a batch renderer: a batch
    /// per texture layout, the rewards, then a batch for the drones whose camera showed a
    /// crash, reset.
    fn batch_pass(&mut self, d: Drones) -> Result<()> {
        let Drones {
            flying,
            collided,
            stopped,
        } = d;
        let k = flying.len();
        let stepped: Vec<usize> = (0..k).filter(|&i| flying[i]).collect();
        self.render_drones(&stepped)?;
        let (frames, reward, input) = (&self.frames, &self.reward, self.input);
        // Each drone's reward on its own, so many drones spread over the cores.
        let parallel = worth_parallel(k, (input.0 * input.1) as usize);
        spread(&mut self.readers, parallel, |i, r| {
            r.ended = flying[i]
                && !collided[i]
                && (stopped[i] || {
                    r.read(&frames[i], input, reward);
                    depth_reward(r.c, reward).1
                });
            Ok(())
        })?;
        let ended: Vec<usize> = (0..k).filter(|&i| self.readers[i].ended).collect();
        if !ended.is_empty() {
            for &i in &ended {
                self.keep_final_view(i);
                self.reset_agent(i);
            }
            self.render_drones(&ended)?;
        }
        Ok(())
    }

    /// The same through a renderer that draws view by view, in one pass over the drones spread
    /// over the cores: each drone's frame, its reward while the depth image is in the cache
    /// and, when it shows a crash, the reset and the next episode's first frame. One fork and
    /// join a step instead of one for each, and no core idles through a reset's lone view.
    fn view_pass(&mut self, d: Drones) -> Result<()> {
        let Drones {
            flying,
            collided,
            stopped,
        } = d;
        let k = flying.len();
        let stepped: Vec<usize> = (0..k).filter(|&i| flying[i]).collect();
        let SimEnv {
            places,
            current,
            renderer,
            frames,
            readers,
            reward,
            input,
            ..
        } = self;
        let views = renderer
            .views()
            .context("the renderer draws batches only")?;
        let place = &mut places[*current];
        let (scenes, starts) = (&place.scenes, &place.starts);
        let mut drones: Vec<_> = place
            .agents
            .iter_mut()
            .zip(frames.iter_mut())
            .zip(readers.iter_mut())
            .map(|((agent, frame), r)| (agent, frame, r))
            .collect();
        let pixels = (input.0 * input.1) as usize;
        spread(
            &mut drones,
            worth_parallel(stepped.len(), pixels),
            |i, (agent, frame, r)| {
                r.ended = false;
                if !flying[i] {
                    return Ok(());
                }
                views.draw(scenes[agent.variant], &agent.pose, frame)?;
                if collided[i] {
                    return Ok(());
                }
                if stopped[i] || {
                    r.read(frame, *input, reward);
                    depth_reward(r.c, reward).1
                } {
                    agent.restart(starts, scenes.len());
                    views.draw(scenes[agent.variant], &agent.pose, &mut r.next)?;
                    r.ended = true;
                }
                Ok(())
            },
        )?;
        // The sensor sees every stepped drone's frame, then an ended one's new lens its next
        // episode's: the order a batch renderer's pass gives it.
        self.sense(stepped.iter().copied())?;
        for i in 0..k {
            if !self.readers[i].ended {
                continue;
            }
            self.keep_final_view(i);
            std::mem::swap(&mut self.frames[i], &mut self.readers[i].next);
            self.new_lens(i);
            self.sense([i])?;
        }
        Ok(())
    }
}

impl Environment for SimEnv {
    fn num_envs(&self) -> usize {
        self.place().agents.len()
    }

    fn num_actions(&self) -> usize {
        self.actions.len()
    }

    fn frame_size(&self) -> (u32, u32) {
        self.input
    }

    fn observation(&self, i: usize) -> &[u8] {
        match self.sensor {
            Some(_) => &self.seen[i],
            None => &self.frames[i].rgb,
        }
    }

    fn depth_grid(&self, i: usize, grid: usize) -> Option<Vec<f32>> {
        let f = &self.frames[i];
        Some(depth_grid(
            &f.depth,
            f.width as usize,
            f.height as usize,
            grid,
            self.reward.max_depth_m,
        ))
    }

    fn step(&mut self, actions: &[usize]) -> Result<Vec<Step>> {
        let all: Vec<Option<usize>> = actions.iter().copied().map(Some).collect();
        let steps = self.step_some(&all)?;
        Ok(steps.into_iter().flatten().collect())
    }
}
/// Too few start poses could be drawn in a world: the world's shape is the cause (no free
/// cell, or too few safe ones), not a failure on the way, so a caller may say what to change.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct TooFewStarts(pub String);
