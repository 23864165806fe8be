//! `jpp.Robot`: a serial chain of a URDF, with forward and inverse kinematics.

use std::path::PathBuf;

use jpp_core::robot::{Chain, IkOptions, IkStatus, IkTarget, RobotModel, solve_ik};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;

use crate::arrays;
use crate::errors::{UnreachableError, to_py};

/// The chain of a URDF from a base link to a tip link. Joint vectors hold
/// the chain's movable joints from base to tip (radians or metres); poses
/// are 4×4 matrices of the tip in the base link's frame.
#[pyclass(module = "jpp._jpp", frozen)]
pub struct Robot {
    chain: Chain,
    base: String,
    tip: String,
}

#[pymethods]
impl Robot {
    /// The chain `base` → `tip` of the URDF at `path` (`package://` URIs
    /// are looked up in `package_dirs`).
    #[staticmethod]
    #[pyo3(signature = (path, base, tip, package_dirs=Vec::new()))]
    fn from_urdf(path: PathBuf, base: String, tip: String, package_dirs: Vec<PathBuf>) -> PyResult<Self> {
        let model = RobotModel::from_urdf_file(&path, &package_dirs).map_err(to_py)?;
        let chain = Chain::new(&model, &base, &tip).map_err(to_py)?;
        Ok(Self { chain, base, tip })
    }

    /// A chain of the bundled iiwa 7 with its three-finger hand (by default
    /// the arm to its flange, as `jpp fk` uses).
    #[staticmethod]
    #[pyo3(signature = (base="iiwa_link_0".to_string(), tip="iiwa_link_ee".to_string()))]
    fn bundled(base: String, tip: String) -> PyResult<Self> {
        let chain = Chain::new(&RobotModel::bundled().map_err(to_py)?, &base, &tip).map_err(to_py)?;
        Ok(Self { chain, base, tip })
    }

    /// Movable joints of the chain.
    #[getter]
    fn dof(&self) -> usize {
        self.chain.dof()
    }

    /// Their names, base to tip.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.chain.joint_names().to_vec()
    }

    /// Lower joint limits (−inf where unlimited).
    #[getter]
    fn lower<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arrays::array1(py, self.chain.lower())
    }

    /// Upper joint limits (+inf where unlimited).
    #[getter]
    fn upper<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arrays::array1(py, self.chain.upper())
    }

    /// The base link.
    #[getter]
    fn base(&self) -> &str {
        &self.base
    }

    /// The tip link.
    #[getter]
    fn tip(&self) -> &str {
        &self.tip
    }

    /// Pose of the tip in the base frame (4×4) at joint values `q`.
    fn fk<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = arrays::vector(q, Some(self.chain.dof()), "q")?;
        let x = self.chain.tip_pose(&q).map_err(to_py)?;
        Ok(arrays::matrix(py, &x))
    }

    /// Joint values that put the tip at `target`: a 4×4 pose, or a position
    /// (3,) for position-only IK. Damped least squares from `seed`
    /// (default: mid-range) and then `restarts` random starts; the result
    /// lies within the joint limits. Raises `UnreachableError` (with the
    /// remaining errors) when no start converges.
    #[pyo3(signature = (target, seed=None, restarts=30, rng_seed=0))]
    fn ik<'py>(
        &self,
        py: Python<'py>,
        target: &Bound<'py, PyAny>,
        seed: Option<Bound<'py, PyAny>>,
        restarts: i128,
        rng_seed: i128,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let restarts: usize = crate::errors::whole(restarts, "restarts")?;
        let rng_seed: u64 = crate::errors::whole(rng_seed, "rng_seed")?;
        let target = if arrays::shape(target, "target")?.len() == 1 {
            IkTarget::position(arrays::fixed::<3>(target, "target (a position)")?.into())
        } else {
            IkTarget::pose(&arrays::isometry(target, "target")?)
        };
        let seed = match seed {
            Some(s) => arrays::vector(&s, Some(self.chain.dof()), "seed")?,
            None => self
                .chain
                .lower()
                .iter()
                .zip(self.chain.upper())
                .map(|(l, u)| if l.is_finite() && u.is_finite() { 0.5 * (l + u) } else { 0.0 })
                .collect(),
        };
        let opts = IkOptions { restarts, seed: rng_seed, ..IkOptions::default() };
        let r = py.detach(|| solve_ik(&self.chain, &target, &seed, &opts)).map_err(to_py)?;
        if r.status != IkStatus::Converged {
            return Err(UnreachableError::new_err(format!(
                "no IK solution after {} starts: best position error {:.4} m, orientation error {:.4} rad",
                1 + opts.restarts,
                r.position_error,
                r.orientation_error
            )));
        }
        Ok(arrays::array1(py, &r.q))
    }

    fn __repr__(&self) -> String {
        format!("Robot(base='{}', tip='{}', dof={})", self.base, self.tip, self.chain.dof())
    }
}
