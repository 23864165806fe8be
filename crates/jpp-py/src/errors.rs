//! The exception tree: every error jpp raises is a `jpp.JppError`.
//!
//! ```text
//! JppError
//! ├── InvalidInputError   bad shapes, NaN points, out-of-range options
//! ├── RobotModelError     a URDF that cannot be read, unknown links, no chain
//! ├── ModelFileError      grasp networks missing or malformed
//! ├── UnreachableError    IK found no configuration for a pose
//! └── CostError           a Python placement cost raised or returned garbage
//! ```
//!
//! A plan that is infeasible, unreachable or has no path is not an
//! exception: it is a `Plan` whose `status` says so, with a `reason`.

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(jpp._jpp, JppError, PyException, "Base of every error jpp raises.");
create_exception!(
    jpp._jpp,
    InvalidInputError,
    JppError,
    "Input that cannot be used: a bad shape, NaN points, an out-of-range option."
);
create_exception!(
    jpp._jpp,
    RobotModelError,
    JppError,
    "A URDF that cannot be read or used: unknown links or joints, no serial chain."
);
create_exception!(jpp._jpp, ModelFileError, JppError, "Grasp network files missing, corrupt or of the wrong shape.");
create_exception!(jpp._jpp, UnreachableError, JppError, "Inverse kinematics found no configuration reaching the pose.");
create_exception!(
    jpp._jpp,
    CostError,
    JppError,
    "A Python placement cost raised, or returned something other than (value, gradient)."
);

/// Adds the exception classes to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("JppError", py.get_type::<JppError>())?;
    m.add("InvalidInputError", py.get_type::<InvalidInputError>())?;
    m.add("RobotModelError", py.get_type::<RobotModelError>())?;
    m.add("ModelFileError", py.get_type::<ModelFileError>())?;
    m.add("UnreachableError", py.get_type::<UnreachableError>())?;
    m.add("CostError", py.get_type::<CostError>())?;
    Ok(())
}

/// The Python exception of a jpp-core error.
pub fn to_py(e: jpp_core::Error) -> PyErr {
    use jpp_core::Error as E;
    let message = e.to_string();
    match e {
        E::Urdf { .. } | E::UnknownName { .. } | E::NotAChain { .. } => RobotModelError::new_err(message),
        E::Model { .. } => ModelFileError::new_err(message),
        _ => InvalidInputError::new_err(message),
    }
}

/// An `InvalidInputError`.
pub fn invalid(message: impl Into<String>) -> PyErr {
    InvalidInputError::new_err(message.into())
}

/// A whole-number argument taken as `i128` and converted here, so that a
/// negative or too large one raises `InvalidInputError` naming it (pyo3's
/// own conversion to an unsigned type raises a bare `OverflowError`; one
/// past i128, ±2**127, still does).
pub fn whole<T: TryFrom<i128>>(v: i128, what: &str) -> PyResult<T> {
    T::try_from(v).map_err(|_| {
        invalid(format!("{what} must be a whole number ≥ 0 that fits {} bits, got {v}", 8 * std::mem::size_of::<T>()))
    })
}
