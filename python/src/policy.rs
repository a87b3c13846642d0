//! `navrl._navrl.Policy`: a navrl checkpoint's network, its Q-values through navrl's own
//! forward pass, and its weights in PyTorch's layout (for `navrl.torch`).

use std::path::PathBuf;
use std::sync::Mutex;

use anyhow::{bail, Result};
use navrl::model::{self, device_for, AlexNetDuel, Backend, CheckpointHeader, Device};
use numpy::ndarray::{Array2, ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::py_err;

/// A trained (or freshly initialised) AlexNetDuel.
#[pyclass(module = "navrl._navrl")]
pub struct Policy {
    /// Boxed: burn's device and tensors are aligned to 64 bytes, more than the 16 a Python
    /// object's memory promises.
    inner: Box<Inner>,
}

pub struct Inner {
    net: Mutex<AlexNetDuel>,
    header: CheckpointHeader,
    device: Device,
}

impl std::ops::Deref for Policy {
    type Target = Inner;
    fn deref(&self) -> &Inner {
        &self.inner
    }
}

impl Policy {
    /// Q-values `[frames][actions]` of a batch of `[N, H, W, 3]` uint8 frames.
    fn q(&self, frames: &[u8], n: usize) -> Result<Vec<f32>> {
        let [h, w] = self.header.net.input;
        let per = h * w * 3;
        let views: Vec<&[u8]> = frames.chunks_exact(per).take(n).collect();
        let net = self
            .net
            .lock()
            .map_err(|_| anyhow::anyhow!("a previous call panicked inside navrl"))?;
        model::q_values(&net, &views, w, h, &self.device)
    }

    /// Q-values of `obs` with the GIL released, and the number of frames.
    fn q_of(
        &self,
        py: Python<'_>,
        obs: &PyReadonlyArrayDyn<'_, u8>,
    ) -> PyResult<(Vec<f32>, usize)> {
        let (frames, n) = self.frames(obs).map_err(py_err)?;
        let q = py.detach(|| self.q(&frames, n)).map_err(py_err)?;
        Ok((q, n))
    }

    /// The frames of `obs` (`[H, W, 3]` or `[N, H, W, 3]` uint8) and how many there are.
    fn frames(&self, obs: &PyReadonlyArrayDyn<'_, u8>) -> Result<(Vec<u8>, usize)> {
        let [h, w] = self.header.net.input;
        let shape = obs.shape();
        let n = match shape {
            [hh, ww, 3] if (*hh, *ww) == (h, w) => 1,
            [n, hh, ww, 3] if (*hh, *ww) == (h, w) => *n,
            _ => bail!(
                "observations of shape {shape:?} do not fit this policy: it takes uint8 frames [N, {h}, {w}, 3] or [{h}, {w}, 3]"
            ),
        };
        // Contiguous arrays are read in place; others (a slice, a transposed view) copied.
        let data = match obs.as_slice() {
            Ok(s) => s.to_vec(),
            Err(_) => obs.as_array().iter().copied().collect(),
        };
        Ok((data, n))
    }
}

#[pymethods]
impl Policy {
    /// Loads a checkpoint (`policy.safetensors`, `online.safetensors`, ...) or a run folder
    /// (its policy); the network comes from the checkpoint's own header.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        py.detach(|| -> Result<Policy> {
            let weights = if path.is_dir() {
                navrl::store::policy_weights(&path)
            } else {
                path
            };
            let header = model::read_header(&weights)?;
            let device = device_for(Backend::Flex)?;
            let (net, header) = model::load(&weights, &header.net, &device)?;
            Ok(Policy {
                inner: Box::new(Inner {
                    net: Mutex::new(net),
                    header,
                    device,
                }),
            })
        })
        .map_err(py_err)
    }

    /// The network's input as (height, width).
    #[getter]
    fn input_shape(&self) -> (usize, usize) {
        let [h, w] = self.header.net.input;
        (h, w)
    }

    #[getter]
    fn num_actions(&self) -> usize {
        self.header.actions
    }

    /// The checkpoint's header: preset, action count, train type, step and the network.
    #[getter]
    fn header<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let h = &self.header;
        let d = PyDict::new(py);
        d.set_item("preset", &h.preset)?;
        d.set_item("actions", h.actions)?;
        d.set_item("train_type", h.train_type.to_string())?;
        d.set_item("step", h.step)?;
        d.set_item("input", h.net.input.to_vec())?;
        d.set_item("fc", h.net.fc.to_vec())?;
        let convs: Vec<(usize, usize, usize, usize, bool)> = h
            .net
            .convs
            .iter()
            .map(|c| (c.out, c.kernel, c.stride, c.pad, c.pool))
            .collect();
        d.set_item("convs", convs)?;
        Ok(d)
    }

    /// Q-values `[N, actions]` (float32) of uint8 frames `[N, H, W, 3]` (or one `[H, W, 3]`).
    fn q_values<'py>(
        &self,
        py: Python<'py>,
        obs: PyReadonlyArrayDyn<'py, u8>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let (q, n) = self.q_of(py, &obs)?;
        let a = Array2::from_shape_vec((n, self.header.actions), q)
            .map_err(|e| py_err(anyhow::anyhow!("q-values: {e}")))?;
        Ok(a.into_pyarray(py))
    }

    /// The greedy action of each frame (int64 `[N]`).
    fn act<'py>(
        &self,
        py: Python<'py>,
        obs: PyReadonlyArrayDyn<'py, u8>,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let (q, _) = self.q_of(py, &obs)?;
        let k = self.header.actions;
        let acts: Vec<i64> = q
            .chunks_exact(k)
            .map(|row| navrl::rl::argmax(row) as i64)
            .collect();
        Ok(acts.into_pyarray(py))
    }

    /// Every weight as a float32 array in PyTorch's layout: `convs.{i}.weight` [out, in, k, k]
    /// and `.bias`; `adv.{l}` / `val.{l}` `.weight` [out, in] (navrl stores [in, out]) and
    /// `.bias`, l = 0..4 for fc6..fc10 of the advantage and value streams.
    fn state_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let weights = self
            .net
            .lock()
            .map_err(|_| py_err(anyhow::anyhow!("a previous call panicked inside navrl")))?
            .named_weights();
        let d = PyDict::new(py);
        for (name, dims, values) in weights {
            let a = ArrayD::from_shape_vec(IxDyn(&dims), values)
                .map_err(|e| py_err(anyhow::anyhow!("{name}: {e}")))?;
            d.set_item(name, a.into_pyarray(py))?;
        }
        Ok(d)
    }
}
