//! `jpp.Plan`: every field of the planner's answer, as numpy arrays.

use numpy::{PyArray1, PyArray2};
use prost::Message;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::arrays;
use crate::errors::invalid;
use jpp_core::planner as core;

/// A pick-and-place plan, or why there is none (`status`, `reason`).
/// Poses are 4×4 matrices in the world frame; joint vectors are arrays of
/// the arm's joints. The same type comes from `Planner.plan` and from the
/// daemon client.
#[pyclass(module = "jpp._jpp", frozen)]
pub struct Plan {
    inner: core::Plan,
    /// The arm's joints, for the shape of an empty `joint_trajectory`.
    dof: usize,
}

impl Plan {
    /// Wraps a core plan made for an arm of `dof` joints.
    pub fn new(inner: core::Plan, dof: usize) -> Self {
        Self { inner, dof }
    }

    /// Wraps a core plan that came without its robot: the joints are
    /// counted from its configurations (0 when it has none).
    fn counted(inner: core::Plan) -> Self {
        let dof = [inner.q_grasp.len(), inner.q_place.len()]
            .into_iter()
            .chain(inner.trajectory.iter().flat_map(|s| s.positions.first().map(Vec::len)))
            .max()
            .unwrap_or(0);
        Self { inner, dof }
    }
}

/// One motion segment of a plan's trajectory.
#[pyclass(module = "jpp._jpp", frozen)]
pub struct Segment {
    inner: core::Segment,
}

/// The smallest margin of a named constraint at the solution (≥ 0 when met).
#[pyclass(module = "jpp._jpp", frozen, get_all)]
pub struct Margin {
    /// Constraint name.
    name: String,
    /// Smallest margin over its rows (metres or radians).
    margin: f64,
    /// Rows of the constraint.
    rows: usize,
}

#[pymethods]
impl Margin {
    fn __repr__(&self) -> String {
        format!("Margin('{}', margin={:.6}, rows={})", self.name, self.margin, self.rows)
    }
}

#[pymethods]
impl Segment {
    /// `to_pregrasp`, `approach`, `lift`, `transfer`, `descend` or `retreat`.
    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }

    /// Whether the object is in the hand.
    #[getter]
    fn carrying(&self) -> bool {
        self.inner.carrying
    }

    /// Whether the palm moves on a straight line (else a joint-space path).
    #[getter]
    fn cartesian(&self) -> bool {
        self.inner.cartesian
    }

    /// The geometric path, (K, dof): a Cartesian segment's two ends, or the
    /// joint-space waypoints.
    #[getter]
    fn waypoints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        arrays::rows_array(py, &self.inner.waypoints, 0)
    }

    /// Times (T,), seconds from the start of the whole trajectory.
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arrays::array1(py, &self.inner.times)
    }

    /// Arm joints at those times, (T, dof).
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        arrays::rows_array(py, &self.inner.positions, 0)
    }

    fn __repr__(&self) -> String {
        format!("Segment('{}', points={}, carrying={})", self.inner.name, self.inner.times.len(), self.inner.carrying)
    }
}

#[pymethods]
impl Plan {
    /// `success`, `infeasible`, `unreachable`, `no_path`, `timeout` or `error`.
    #[getter]
    fn status(&self) -> &'static str {
        self.inner.status.name()
    }

    /// Why it is not a success, in words (empty on success).
    #[getter]
    fn reason(&self) -> &str {
        &self.inner.reason
    }

    /// Whether the plan can be executed.
    #[getter]
    fn succeeded(&self) -> bool {
        self.inner.succeeded()
    }

    /// Which planner made it: `joint`, `sequential` or `sampling`.
    #[getter]
    fn planner(&self) -> &'static str {
        self.inner.planner.name()
    }

    /// Palm pose at the grasp.
    #[getter]
    fn grasp_palm<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::matrix(py, &self.inner.grasp_palm)
    }

    /// Palm pose at the place.
    #[getter]
    fn place_palm<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::matrix(py, &self.inner.place_palm)
    }

    /// Hand preshape (radians).
    #[getter]
    fn preshape(&self) -> f64 {
        self.inner.preshape
    }

    /// Arm joints at the grasp.
    #[getter]
    fn q_grasp<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arrays::array1(py, &self.inner.q_grasp)
    }

    /// Arm joints at the place.
    #[getter]
    fn q_place<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arrays::array1(py, &self.inner.q_place)
    }

    /// Maps the object's points from where they were seen to where they are placed.
    #[getter]
    fn place_transform<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::matrix(py, &self.inner.place_transform)
    }

    /// The object frame's pose at the place (its origin: the cloud's centroid).
    #[getter]
    fn object_pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::matrix(py, &self.inner.object_pose)
    }

    /// The SDF clearance the placed object keeps from the place scene
    /// (metres): the object clearance, or the narrower fallback where no
    /// plan kept that.
    #[getter]
    fn object_clearance(&self) -> f64 {
        self.inner.object_clearance
    }

    /// How far below the place pose the palm can go on straight down with
    /// the arm and the hand clear of the scene (metres; the tables left
    /// out): how far a guarded descent that has not set the object down by
    /// the place pose may go on. 0 where the motion was not planned.
    #[getter]
    fn descent_allowance(&self) -> f64 {
        self.inner.descent_allowance
    }

    /// Predicted grasp success probability F.
    #[getter]
    fn grasp_probability(&self) -> f64 {
        self.inner.grasp_probability
    }

    /// Placement cost H.
    #[getter]
    fn place_cost(&self) -> f64 {
        self.inner.place_cost
    }

    /// Placement likelihood G = exp(−α H).
    #[getter]
    fn place_likelihood(&self) -> f64 {
        self.inner.place_likelihood
    }

    /// The solver's objective.
    #[getter]
    fn objective(&self) -> f64 {
        self.inner.objective
    }

    /// Margins of every constraint at the solution.
    #[getter]
    fn margins(&self) -> Vec<Margin> {
        self.inner.margins.iter().map(|m| Margin { name: m.name.clone(), margin: m.margin, rows: m.rows }).collect()
    }

    /// The motion, segment by segment (empty unless it was planned).
    #[getter]
    fn trajectory(&self) -> Vec<Segment> {
        self.inner.trajectory.iter().map(|s| Segment { inner: s.clone() }).collect()
    }

    /// Seconds per stage: `sdf`, `priors`, `solve`, `motion`, `total`.
    #[getter]
    fn timings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let t = &self.inner.timings;
        let d = PyDict::new(py);
        for (k, v) in
            [("sdf", t.sdf), ("priors", t.priors), ("solve", t.solve), ("motion", t.motion), ("total", t.total)]
        {
            d.set_item(k, v)?;
        }
        Ok(d)
    }

    /// Candidates tried (solver starts, or sampled pairs).
    #[getter]
    fn starts(&self) -> usize {
        self.inner.starts
    }

    /// Of them, those that ended feasible.
    #[getter]
    fn feasible_starts(&self) -> usize {
        self.inner.feasible_starts
    }

    /// The whole trajectory as one array of (time, q…) rows, (T, 1 + dof),
    /// segments joined end to end; (0, 1 + dof) for a plan without one (a
    /// plan read with `from_protobuf` counts dof from its joint vectors).
    fn joint_trajectory<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows: Vec<Vec<f64>> = self
            .inner
            .trajectory
            .iter()
            .flat_map(|s| {
                s.times.iter().zip(&s.positions).map(|(t, q)| std::iter::once(*t).chain(q.iter().copied()).collect())
            })
            .collect();
        // A failed plan has no trajectory, and may have no configurations to
        // count the joints by: then the robot's.
        arrays::rows_array(py, &rows, 1 + self.dof)
    }

    /// The plan as JSON text (the format `jpp plan` writes).
    fn to_json(&self) -> String {
        self.inner.to_json().to_string()
    }

    /// The plan as an encoded `jpp.v1.Plan` protobuf message.
    fn to_protobuf<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &jpp_api::plan_message(&self.inner).encode_to_vec())
    }

    /// A plan from an encoded `jpp.v1.Plan` message (as the daemon sends).
    #[staticmethod]
    fn from_protobuf(data: &[u8]) -> PyResult<Self> {
        let msg = jpp_api::pb::Plan::decode(data).map_err(|e| invalid(format!("not a jpp.v1.Plan message: {e}")))?;
        Ok(Self::counted(jpp_api::plan_from(&msg).map_err(|e| invalid(e.message))?))
    }

    /// Plans are equal when every field is, the timings aside (the same
    /// request planned twice gives equal plans, in different times).
    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        let content = |p: &core::Plan| jpp_api::pb::Plan { timings: None, ..jpp_api::plan_message(p) };
        other.cast::<Plan>().is_ok_and(|o| content(&o.get().inner) == content(&self.inner))
    }

    fn __repr__(&self) -> String {
        let mut s = format!("Plan(status='{}', planner='{}'", self.status(), self.planner());
        if self.inner.succeeded() {
            s += &format!(
                ", grasp_probability={:.3}, place_cost={:.4}, segments={}",
                self.inner.grasp_probability,
                self.inner.place_cost,
                self.inner.trajectory.len()
            );
        } else {
            s += &format!(", reason='{}'", self.inner.reason);
        }
        s + ")"
    }
}
