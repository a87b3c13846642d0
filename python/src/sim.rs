//! `navrl._navrl.Sim`: N drones of one navrl environment, stepped and rendered together, with
//! Gymnasium's autoreset rules applied on top of navrl's own (a crashed drone is reset at
//! once). The drones step and render with the GIL released; observations reach numpy without
//! a copy at the boundary (each step gathers them once into a batch the array then owns).

use std::sync::Mutex;

use anyhow::{bail, Context, Result};
use navrl::config::Config;
use navrl::env::{Environment, SimEnv, SimEnvBuilder};
use navrl::sim::{DronePose, Library, Vec3};
use numpy::ndarray::{Array2, Array3, Array4};
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::py_err;

/// When a drone whose episode ended starts its next one (Gymnasium's `AutoresetMode`).
#[derive(Clone, Copy, PartialEq, Eq)]
enum Autoreset {
    /// The step that ends an episode returns its last observation; the next step ignores the
    /// drone's action and returns the new episode's first observation with reward 0.
    NextStep,
    /// The step that ends an episode returns the new episode's first observation and the last
    /// one in `info["final_obs"]`.
    SameStep,
}

/// Why a drone waits for its next episode (next-step autoreset only).
#[derive(Clone, Copy, PartialEq, Eq)]
enum Waiting {
    No,
    /// It crashed: navrl already reset it.
    Crashed,
    /// Its time ran out: it restarts on the next step.
    Truncated,
}

/// One drone's last view (same-step autoreset): RGB and, when observed, depth.
type Final = (Vec<u8>, Option<Vec<f32>>);

/// What a step gives back, gathered with the GIL released.
struct StepOut {
    rgb: Vec<u8>,
    depth: Option<Vec<f32>>,
    reward: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    crash: Vec<&'static str>,
    distance_m: Vec<f32>,
    pose: Vec<f32>,
    finals: Vec<Option<Final>>,
}

struct Core {
    cfg: Config,
    library: Library,
    env_name: String,
    num: usize,
    sim: SimEnv,
    mode: Autoreset,
    depth: bool,
    max_steps: Option<u64>,
    waiting: Vec<Waiting>,
    steps: Vec<u64>,
}

impl Core {
    fn build_sim(cfg: &Config, library: &Library, env: &str, num: usize) -> Result<SimEnv> {
        SimEnvBuilder::new(cfg, library, &[env])?
            .agents(num)
            .keep_final(true)
            .build()
    }

    /// Every drone at a new episode; with a seed, the environment is rebuilt under it (the
    /// starts, the action noise and the textures all follow the seed).
    fn reset(&mut self, seed: Option<u64>) -> Result<()> {
        match seed {
            Some(seed) => {
                self.cfg.seed = seed;
                self.sim = Self::build_sim(&self.cfg, &self.library, &self.env_name, self.num)?;
            }
            None => {
                for i in 0..self.num {
                    if self.waiting[i] != Waiting::Crashed {
                        self.sim.restart_drone(i)?;
                    }
                }
            }
        }
        self.waiting.fill(Waiting::No);
        self.steps.fill(0);
        Ok(())
    }

    fn step(&mut self, actions: &[i64]) -> Result<StepOut> {
        let n = self.num;
        if actions.len() != n {
            bail!("got {} actions for {n} drones", actions.len());
        }
        let space = self.sim.num_actions();
        let mut chosen = Vec::with_capacity(n);
        for (i, &a) in actions.iter().enumerate() {
            if a < 0 || a as usize >= space {
                bail!("action {a} of drone {i} is out of range (the action space has {space})");
            }
            chosen.push((self.waiting[i] == Waiting::No).then_some(a as usize));
        }
        for i in 0..n {
            if self.waiting[i] == Waiting::Truncated {
                self.sim.restart_drone(i)?;
            }
        }
        let results = self.sim.step_some(&chosen)?;
        let mut out = StepOut {
            rgb: Vec::new(),
            depth: None,
            reward: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            crash: vec![""; n],
            distance_m: vec![0.0; n],
            pose: Vec::with_capacity(4 * n),
            finals: vec![None; n],
        };
        // Which view each drone's observation is: its last (ended, next-step) or its current.
        let mut last_view = vec![false; n];
        for (i, r) in results.iter().enumerate() {
            let Some(s) = r else {
                // Waiting: the new episode's first observation, reward 0.
                self.waiting[i] = Waiting::No;
                self.steps[i] = 0;
                continue;
            };
            self.steps[i] += 1;
            out.reward[i] = s.reward;
            out.distance_m[i] = s.episode_m;
            out.crash[i] = s.crash.map_or("", |c| c.name());
            let timed_out = self.max_steps.is_some_and(|m| self.steps[i] >= m);
            if s.done {
                out.terminated[i] = true;
            } else if timed_out {
                out.truncated[i] = true;
            } else {
                continue;
            }
            self.steps[i] = 0;
            match self.mode {
                Autoreset::NextStep => {
                    last_view[i] = s.done;
                    self.waiting[i] = if s.done {
                        Waiting::Crashed
                    } else {
                        Waiting::Truncated
                    };
                }
                Autoreset::SameStep => {
                    out.finals[i] = Some(if s.done {
                        let v = self
                            .sim
                            .final_view(i)
                            .context("an ended episode without its last view")?;
                        (v.observation.clone(), self.depth.then(|| v.depth.clone()))
                    } else {
                        let view = self.current(i);
                        self.sim.restart_drone(i)?;
                        view
                    });
                }
            }
        }
        let (w, h) = self.sim.frame_size();
        let px = (w * h) as usize;
        out.rgb.reserve(3 * px * n);
        let mut depth = self.depth.then(|| Vec::with_capacity(px * n));
        for (i, &last) in last_view.iter().enumerate() {
            let final_view = self.sim.final_view(i).filter(|_| last);
            match final_view {
                Some(v) => out.rgb.extend_from_slice(&v.observation),
                None => out.rgb.extend_from_slice(self.sim.observation(i)),
            }
            match (depth.as_mut(), final_view) {
                (Some(d), Some(v)) => d.extend_from_slice(&v.depth),
                (Some(d), None) => self.sim.append_depth(i, d),
                (None, _) => {}
            }
        }
        out.depth = depth;
        for p in self.sim.poses() {
            out.pose.extend([p.pos.x, p.pos.y, p.pos.z, p.yaw]);
        }
        Ok(out)
    }

    /// Every drone at its pose `[x, y, z, yaw]`, each starting an episode there.
    fn place(&mut self, poses: &[[f32; 4]]) -> Result<()> {
        let poses: Vec<DronePose> = poses
            .iter()
            .map(|&[x, y, z, yaw]| DronePose {
                pos: Vec3::new(x, y, z),
                yaw,
            })
            .collect();
        if let Some(p) = poses.iter().find(|p| {
            !(p.pos.x.is_finite()
                && p.pos.y.is_finite()
                && p.pos.z.is_finite()
                && p.yaw.is_finite())
        }) {
            bail!("pose {p:?} is not finite");
        }
        self.sim.place_drones(&poses)?;
        self.waiting.fill(Waiting::No);
        self.steps.fill(0);
        Ok(())
    }

    /// Drone `i`'s current observation (RGB, and depth when observed).
    fn current(&self, i: usize) -> Final {
        let depth = self.depth.then(|| {
            let mut d = Vec::new();
            self.sim.depth_into(i, &mut d);
            d
        });
        (self.sim.observation(i).to_vec(), depth)
    }

    /// Every drone's observation as one batch: RGB [N, H, W, 3], depth [N, H, W].
    fn observations(&self) -> (Vec<u8>, Option<Vec<f32>>) {
        let mut rgb = Vec::new();
        let mut depth = self.depth.then(Vec::new);
        for i in 0..self.num {
            rgb.extend_from_slice(self.sim.observation(i));
            if let Some(d) = depth.as_mut() {
                self.sim.append_depth(i, d);
            }
        }
        (rgb, depth)
    }
}

/// N drones in one navrl environment (see the Python `navrl.VectorEnv`).
#[pyclass(module = "navrl._navrl")]
pub struct Sim {
    /// Boxed: navrl's types may be aligned beyond the 16 bytes a Python object's memory
    /// promises.
    core: Box<Mutex<Core>>,
    width: u32,
    height: u32,
    actions: usize,
    num: usize,
    renderer: String,
    far_m: f32,
}

impl Sim {
    fn lock(&self) -> Result<std::sync::MutexGuard<'_, Core>> {
        self.core
            .lock()
            .map_err(|_| anyhow::anyhow!("a previous call panicked inside navrl"))
    }

    /// A batch of frames as a numpy array that owns the buffer (no copy).
    fn frames<'py>(&self, py: Python<'py>, rgb: Vec<u8>, n: usize) -> PyResult<Bound<'py, PyAny>> {
        let (w, h) = (self.width as usize, self.height as usize);
        let a = Array4::from_shape_vec((n, h, w, 3), rgb)
            .map_err(|e| py_err(anyhow::anyhow!("observation batch: {e}")))?;
        Ok(a.into_pyarray(py).into_any())
    }

    fn depths<'py>(&self, py: Python<'py>, d: Vec<f32>, n: usize) -> PyResult<Bound<'py, PyAny>> {
        let (w, h) = (self.width as usize, self.height as usize);
        let a = Array3::from_shape_vec((n, h, w), d)
            .map_err(|e| py_err(anyhow::anyhow!("depth batch: {e}")))?;
        Ok(a.into_pyarray(py).into_any())
    }

    /// `f` on the drones with the GIL released, then every drone's `(rgb, depth or None)`.
    fn then_observe<'py>(
        &self,
        py: Python<'py>,
        f: impl FnOnce(&mut Core) -> Result<()> + Send,
    ) -> PyResult<(Bound<'py, PyAny>, Option<Bound<'py, PyAny>>)> {
        let (rgb, depth) = py
            .detach(|| -> Result<_> {
                let mut core = self.lock()?;
                f(&mut core)?;
                Ok(core.observations())
            })
            .map_err(py_err)?;
        self.obs_pair(py, rgb, depth, self.num)
    }

    /// `(rgb, depth or None)` for a batch of `n` drones.
    fn obs_pair<'py>(
        &self,
        py: Python<'py>,
        rgb: Vec<u8>,
        depth: Option<Vec<f32>>,
        n: usize,
    ) -> PyResult<(Bound<'py, PyAny>, Option<Bound<'py, PyAny>>)> {
        let depth = depth.map(|d| self.depths(py, d, n)).transpose()?;
        Ok((self.frames(py, rgb, n)?, depth))
    }
}

#[pymethods]
impl Sim {
    /// `env`: a library environment's name; `overrides`: `key=value` strings as with
    /// `navrl ... --set`; `autoreset`: "next_step" or "same_step".
    #[new]
    // Python's keyword arguments, one per option.
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (env, num_envs, preset, overrides, depth, autoreset, max_episode_steps=None))]
    fn new(
        py: Python<'_>,
        env: &str,
        num_envs: usize,
        preset: &str,
        overrides: Vec<String>,
        depth: bool,
        autoreset: &str,
        max_episode_steps: Option<u64>,
    ) -> PyResult<Self> {
        let mode = match autoreset {
            "next_step" => Autoreset::NextStep,
            "same_step" => Autoreset::SameStep,
            other => {
                return Err(py_err(anyhow::anyhow!(
                    "autoreset {other:?} is not one of \"next_step\", \"same_step\""
                )))
            }
        };
        if num_envs == 0 {
            return Err(py_err(anyhow::anyhow!("num_envs must be at least 1")));
        }
        if max_episode_steps == Some(0) {
            return Err(py_err(anyhow::anyhow!(
                "max_episode_steps must be at least 1"
            )));
        }
        let core = py
            .detach(|| -> Result<Core> {
                let cfg = Config::load(preset, &overrides)?;
                let library = Library::from_config(&cfg.library)?;
                let env_name = library.get(env)?.name.clone();
                let sim = Core::build_sim(&cfg, &library, &env_name, num_envs)?;
                Ok(Core {
                    cfg,
                    library,
                    env_name,
                    num: num_envs,
                    sim,
                    mode,
                    depth,
                    max_steps: max_episode_steps,
                    waiting: vec![Waiting::No; num_envs],
                    steps: vec![0; num_envs],
                })
            })
            .map_err(py_err)?;
        let (width, height) = core.sim.frame_size();
        Ok(Sim {
            width,
            height,
            actions: core.sim.num_actions(),
            num: num_envs,
            renderer: core.sim.renderer_name(),
            far_m: core.cfg.camera.far_m,
            core: Box::new(Mutex::new(core)),
        })
    }

    #[getter]
    fn width(&self) -> u32 {
        self.width
    }

    #[getter]
    fn height(&self) -> u32 {
        self.height
    }

    #[getter]
    fn num_actions(&self) -> usize {
        self.actions
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.num
    }

    /// The camera's far plane: no depth is larger.
    #[getter]
    fn far_m(&self) -> f32 {
        self.far_m
    }

    #[getter]
    fn renderer(&self) -> String {
        self.renderer.clone()
    }

    /// The environment's name as the library spells it.
    #[getter]
    fn env_name(&self) -> PyResult<String> {
        Ok(self.lock().map_err(py_err)?.env_name.clone())
    }

    /// The whole config the drones run under, as TOML.
    fn config_toml(&self) -> PyResult<String> {
        self.lock().map_err(py_err)?.cfg.to_toml().map_err(py_err)
    }

    /// Starts a new episode for every drone; returns `(rgb, depth or None)`.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<(Bound<'py, PyAny>, Option<Bound<'py, PyAny>>)> {
        self.then_observe(py, |core| core.reset(seed))
    }

    /// Puts drone i at `poses[i]` (`[x, y, z, yaw]`, metres and radians) and starts its
    /// episode there; returns `(rgb, depth or None)`.
    fn place<'py>(
        &self,
        py: Python<'py>,
        poses: Vec<[f32; 4]>,
    ) -> PyResult<(Bound<'py, PyAny>, Option<Bound<'py, PyAny>>)> {
        self.then_observe(py, |core| core.place(&poses))
    }

    /// The `n` start poses `navrl eval-msf` flies from in this environment under this config
    /// (`[n, 4]`: x, y, z, yaw); no drone moves.
    fn msf_starts<'py>(&self, py: Python<'py>, n: usize) -> PyResult<Bound<'py, PyAny>> {
        let poses = py
            .detach(|| -> Result<Vec<f32>> {
                let mut core = self.lock()?;
                let Core {
                    sim, cfg, env_name, ..
                } = &mut *core;
                let starts = navrl::eval::msf_starts_in(sim, cfg, env_name, n)?;
                Ok(starts
                    .iter()
                    .flat_map(|p| [p.pos.x, p.pos.y, p.pos.z, p.yaw])
                    .collect())
            })
            .map_err(py_err)?;
        let a = Array2::from_shape_vec((n, 4), poses)
            .map_err(|e| py_err(anyhow::anyhow!("starts: {e}")))?;
        Ok(a.into_pyarray(py).into_any())
    }

    /// One step of every drone: `(rgb, depth or None, reward, terminated, truncated, info)`,
    /// where `info` holds per-drone arrays `crash`, `distance_m`, `pose` (x, y, z, yaw) and,
    /// with same-step autoreset, `final_obs` (a list: None or the ended episode's last view).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: Vec<i64>,
    ) -> PyResult<(
        Bound<'py, PyAny>,
        Option<Bound<'py, PyAny>>,
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyDict>,
    )> {
        let out = py
            .detach(|| -> Result<StepOut> {
                let mut core = self.lock()?;
                core.step(&actions)
            })
            .map_err(py_err)?;
        let n = self.num;
        let (rgb, depth) = self.obs_pair(py, out.rgb, out.depth, n)?;
        let info = PyDict::new(py);
        info.set_item("crash", out.crash)?;
        info.set_item("distance_m", out.distance_m.into_pyarray(py))?;
        let pose = Array2::from_shape_vec((n, 4), out.pose)
            .map_err(|e| py_err(anyhow::anyhow!("poses: {e}")))?;
        info.set_item("pose", pose.into_pyarray(py))?;
        if out.finals.iter().any(Option::is_some) {
            let finals = out
                .finals
                .into_iter()
                .map(|f| f.map(|(r, d)| self.obs_pair(py, r, d, 1)).transpose())
                .collect::<PyResult<Vec<_>>>()?;
            info.set_item("final_obs", finals)?;
        }
        Ok((
            rgb,
            depth,
            out.reward.into_pyarray(py),
            out.terminated.into_pyarray(py),
            out.truncated.into_pyarray(py),
            info,
        ))
    }
}

/// The library's environments: `(name, role, description)` for every built-in one and every
/// file in `preset`'s `library.env_dirs`.
#[pyfunction]
#[pyo3(signature = (preset="cpu", overrides=Vec::new()))]
pub fn environments(
    preset: &str,
    overrides: Vec<String>,
) -> PyResult<Vec<(String, String, String)>> {
    let cfg = Config::load(preset, &overrides).map_err(py_err)?;
    let library = Library::from_config(&cfg.library).map_err(py_err)?;
    Ok(library
        .envs
        .iter()
        .map(|e| {
            let role = format!("{:?}", e.role).to_lowercase();
            (e.name.clone(), role, e.description.clone())
        })
        .collect())
}
