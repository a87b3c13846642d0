//! `navrl._navrl`: the native module under the Python package `navrl`. It holds navrl's
//! simulator (`Sim`, many drones stepped and rendered together) and navrl's policies
//! (`Policy`); the Gymnasium classes over them are Python, in `navrl/`.

#![deny(unsafe_code)]

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

mod policy;
mod sim;

/// navrl's error, with its whole chain of context, as a Python `ValueError`.
fn py_err(e: anyhow::Error) -> PyErr {
    PyValueError::new_err(format!("{e:#}"))
}

#[pymodule]
fn _navrl(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // Each step hands numpy new batches of a few hundred kB: glibc would map and unmap each
    // one, a page fault per 4 kB, a large part of a small step. Kept in
    // the heap, as the navrl binary keeps its blocks, a freed batch serves the next step.
    navrl::model::keep_large_blocks();
    m.add_class::<sim::Sim>()?;
    m.add_class::<policy::Policy>()?;
    m.add_function(wrap_pyfunction!(sim::environments, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
