//! `jpp.Planner`, the tasks, the table, and placement costs written in Python.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use jpp_core::grasp::GraspModel;
use jpp_core::planner::{
    self as core, HandArm, PlaceCost, PlannerKind, PlannerOptions, PoseGradient, RobotLinks, Scene,
};
use jpp_core::robot::RobotModel;
use nalgebra::{Isometry3, Point3, Vector3};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays;
use crate::errors::{CostError, invalid, to_py};
use crate::plan::Plan;

/// The placement table: the rectangle `min`–`max` (x, y) at height `z`
/// (world, metres). Placements stay inside it.
#[pyclass(module = "jpp._jpp", frozen)]
#[derive(Clone)]
pub struct Table {
    pub(crate) inner: core::Table,
}

#[pymethods]
impl Table {
    #[new]
    #[pyo3(signature = (min, max, z=0.0))]
    fn new(min: &Bound<'_, PyAny>, max: &Bound<'_, PyAny>, z: f64) -> PyResult<Self> {
        let inner = core::Table { min: arrays::fixed::<2>(min, "min")?, max: arrays::fixed::<2>(max, "max")?, z };
        inner.validate().map_err(to_py)?;
        Ok(Self { inner })
    }

    /// Lower (x, y) corner.
    #[getter]
    fn min(&self) -> [f64; 2] {
        self.inner.min
    }

    /// Upper (x, y) corner.
    #[getter]
    fn max(&self) -> [f64; 2] {
        self.inner.max
    }

    /// Height of the top surface.
    #[getter]
    fn z(&self) -> f64 {
        self.inner.z
    }

    fn __repr__(&self) -> String {
        format!("Table(min={:?}, max={:?}, z={})", self.inner.min, self.inner.max, self.inner.z)
    }
}

/// Task (Eq. 6): bring the object's origin (its cloud's centroid) to
/// `position` with its principal axis at `yaw` (radians, modulo π).
#[pyclass(module = "jpp._jpp", frozen)]
pub struct TargetPose {
    #[pyo3(get)]
    position: [f64; 3],
    #[pyo3(get)]
    yaw: f64,
    #[pyo3(get)]
    yaw_weight: f64,
}

#[pymethods]
impl TargetPose {
    #[new]
    #[pyo3(signature = (position, yaw=0.0, yaw_weight=0.01))]
    fn new(position: &Bound<'_, PyAny>, yaw: f64, yaw_weight: f64) -> PyResult<Self> {
        let position = arrays::fixed::<3>(position, "position")?;
        if !(yaw.is_finite() && yaw_weight.is_finite() && yaw_weight >= 0.0) {
            return Err(invalid(format!("yaw ({yaw}) must be finite and yaw_weight ({yaw_weight}) ≥ 0")));
        }
        Ok(Self { position, yaw, yaw_weight })
    }

    fn __repr__(&self) -> String {
        format!("TargetPose(position={:?}, yaw={}, yaw_weight={})", self.position, self.yaw, self.yaw_weight)
    }
}

/// Task (Eq. 7): pack tightly, keeping the bounding box of everything on
/// the table small.
#[pyclass(module = "jpp._jpp", frozen)]
pub struct Pack {}

#[pymethods]
impl Pack {
    #[new]
    fn new() -> Self {
        Self {}
    }

    fn __repr__(&self) -> &'static str {
        "Pack()"
    }
}

/// Task (Eq. 8): stack on whatever stands at `xy`, centred on its top face,
/// as low as possible; orientation free (SE(3)), resting on a face of the
/// object's frame box.
#[pyclass(module = "jpp._jpp", frozen)]
pub struct Stack {
    #[pyo3(get)]
    xy: [f64; 2],
}

#[pymethods]
impl Stack {
    #[new]
    fn new(xy: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(Self { xy: arrays::fixed::<2>(xy, "xy")? })
    }

    fn __repr__(&self) -> String {
        format!("Stack(xy={:?})", self.xy)
    }
}

/// Task (Eq. 9): place onto the line through `point` (x, y) at `angle`
/// (radians from +x).
#[pyclass(module = "jpp._jpp", frozen)]
pub struct Inline {
    #[pyo3(get)]
    point: [f64; 2],
    #[pyo3(get)]
    angle: f64,
}

#[pymethods]
impl Inline {
    #[new]
    fn new(point: &Bound<'_, PyAny>, angle: f64) -> PyResult<Self> {
        if !angle.is_finite() {
            return Err(invalid("angle must be finite"));
        }
        Ok(Self { point: arrays::fixed::<2>(point, "point")?, angle })
    }

    fn __repr__(&self) -> String {
        format!("Inline(point={:?}, angle={})", self.point, self.angle)
    }
}

/// A placement cost H written in Python: `fn(pose, points) -> (H, grad)`.
///
/// `pose` is the object's pose at the place (4×4, world) and `points` its
/// collision points there ((N, 3), world). `grad` is 6 numbers
/// `[force, torque]`: for a small motion of the object that moves its
/// origin by `dc` and turns it by the world-frame angle vector `ω`,
/// `dH = force·dc + torque·ω`. A cost of the points alone, with
/// `∂H/∂x_i = g_i`, has `force = Σ g_i` and `torque = Σ (x_i − c) × g_i`
/// (`c` the pose's translation). The planner maximises `−alpha·H` among
/// its terms; `free_orientation=True` lets the object turn freely (SE(3)),
/// else it stays upright. The function is called from the planner's
/// threads, each holding the GIL for one call. After an exception (or a
/// return value that is not `(finite H, 6 numbers)`) the planner's further
/// evaluations return NaN without calling Python, so the solve ends
/// quickly, and `Planner.plan` raises a `CostError` with the original
/// exception as its `__cause__`.
#[pyclass(module = "jpp._jpp", frozen)]
pub struct CustomCost {
    function: Py<PyAny>,
    name: String,
    alpha: f64,
    free_orientation: bool,
}

impl CustomCost {
    /// The cost for one plan, with its own error slot.
    fn instance(&self, py: Python<'_>) -> PyCost {
        PyCost {
            function: self.function.clone_ref(py),
            name: self.name.clone(),
            alpha: self.alpha,
            free_orientation: self.free_orientation,
            error: Mutex::new(None),
        }
    }
}

#[pymethods]
impl CustomCost {
    #[new]
    #[pyo3(signature = (function, alpha=100.0, name="custom".to_string(), free_orientation=false))]
    fn new(function: Bound<'_, PyAny>, alpha: f64, name: String, free_orientation: bool) -> PyResult<Self> {
        if !function.is_callable() {
            return Err(invalid("CustomCost needs a callable fn(pose, points) -> (value, gradient)"));
        }
        if !(alpha.is_finite() && alpha > 0.0) {
            return Err(invalid(format!("alpha must be finite and > 0, got {alpha}")));
        }
        Ok(Self { function: function.unbind(), name, alpha, free_orientation })
    }

    /// Calls the cost as the planner does, checking what it returns:
    /// `(H, grad)` with `grad` a (6,) array.
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        pose: &Bound<'py, PyAny>,
        points: &Bound<'py, PyAny>,
    ) -> PyResult<(f64, Bound<'py, PyArray1<f64>>)> {
        let x = arrays::isometry(pose, "pose")?;
        let pts = arrays::points(points, "points", true)?;
        let mut g = PoseGradient::default();
        let h = self.instance(py).call(py, &x, &pts, &mut g)?;
        let grad = [g.force.x, g.force.y, g.force.z, g.torque.x, g.torque.y, g.torque.z];
        Ok((h, arrays::array1(py, &grad)))
    }

    /// Its name (in plans and errors).
    #[getter]
    fn name(&self) -> &str {
        &self.name
    }

    /// α of the likelihood G = exp(−α H).
    #[getter]
    fn alpha(&self) -> f64 {
        self.alpha
    }

    /// Whether the object may turn freely.
    #[getter]
    fn free_orientation(&self) -> bool {
        self.free_orientation
    }

    fn __repr__(&self) -> String {
        format!("CustomCost(name='{}', alpha={})", self.name, self.alpha)
    }
}

/// The [`PlaceCost`] behind a [`CustomCost`], one per plan. The first
/// error a call meets is kept; later calls return NaN without calling
/// Python, and the plan raises it.
struct PyCost {
    function: Py<PyAny>,
    name: String,
    alpha: f64,
    free_orientation: bool,
    error: Mutex<Option<PyErr>>,
}

impl PyCost {
    fn call(
        &self,
        py: Python<'_>,
        pose: &Isometry3<f64>,
        points: &[Point3<f64>],
        grad: &mut PoseGradient,
    ) -> PyResult<f64> {
        let out = self.function.call1(py, (arrays::matrix(py, pose), arrays::points_array(py, points)))?;
        let (h, g): (f64, Bound<'_, PyAny>) = out.extract(py).map_err(|_| {
            CostError::new_err(format!("cost '{}' must return (value, gradient), got {}", self.name, out.bind(py)))
        })?;
        let g = arrays::fixed::<6>(&g, "the gradient [force, torque]")
            .map_err(|e| CostError::new_err(format!("cost '{}': {}", self.name, e.value(py))))?;
        if !h.is_finite() {
            return Err(CostError::new_err(format!("cost '{}' returned {h}", self.name)));
        }
        grad.force += Vector3::new(g[0], g[1], g[2]);
        grad.torque += Vector3::new(g[3], g[4], g[5]);
        Ok(h)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Option<PyErr>> {
        self.error.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

impl PlaceCost for PyCost {
    fn name(&self) -> &str {
        &self.name
    }
    fn alpha(&self) -> f64 {
        self.alpha
    }
    fn free_orientation(&self) -> bool {
        self.free_orientation
    }
    fn eval(&self, pose: &Isometry3<f64>, points: &[Point3<f64>], grad: &mut PoseGradient) -> f64 {
        if self.lock().is_some() {
            return f64::NAN;
        }
        // `try_attach`: an abandoned (interrupted) plan may still be running
        // while the interpreter exits; it then gets NaN, not a panic.
        Python::try_attach(|py| {
            let mut g = PoseGradient::default();
            match self.call(py, pose, points, &mut g) {
                Ok(h) => {
                    grad.force += g.force;
                    grad.torque += g.torque;
                    h
                }
                Err(e) => {
                    self.lock().get_or_insert(e);
                    f64::NAN
                }
            }
        })
        .unwrap_or(f64::NAN)
    }
}

/// The task object's core task, and the Python cost behind it if any.
fn task_of(task: &Bound<'_, PyAny>) -> PyResult<(core::Task, Option<Arc<PyCost>>)> {
    if let Ok(t) = task.cast::<TargetPose>() {
        let t = t.get();
        return Ok((core::Task::Target { position: t.position.into(), yaw: t.yaw, yaw_weight: t.yaw_weight }, None));
    }
    if task.cast::<Pack>().is_ok() {
        return Ok((core::Task::Pack, None));
    }
    if let Ok(t) = task.cast::<Stack>() {
        return Ok((core::Task::Stack { xy: t.get().xy }, None));
    }
    if let Ok(t) = task.cast::<Inline>() {
        let t = t.get();
        return Ok((core::Task::Inline { point: t.point, angle: t.angle }, None));
    }
    if let Ok(t) = task.cast::<CustomCost>() {
        let cost = Arc::new(t.get().instance(task.py()));
        return Ok((core::Task::Custom(cost.clone()), Some(cost)));
    }
    Err(invalid(format!("task must be TargetPose, Pack, Stack, Inline or CustomCost, got {}", task.get_type().name()?)))
}

fn table_of(table: &Bound<'_, PyAny>) -> PyResult<core::Table> {
    if let Ok(t) = table.cast::<Table>() {
        return Ok(t.get().inner);
    }
    let v = arrays::fixed::<5>(table, "table (Table or x0, y0, x1, y1, z)")?;
    let t = core::Table { min: [v[0], v[1]], max: [v[2], v[3]], z: v[4] };
    t.validate().map_err(to_py)?;
    Ok(t)
}

/// What a request says of the scene besides the object, checked: the place
/// cloud, the clutter at the pick, the table, and the camera origins of the
/// place and the grasp cloud.
struct PlaceSide {
    place: Vec<Point3<f64>>,
    place_labels: Option<Vec<u32>>,
    grasp: Option<Vec<Point3<f64>>>,
    table: core::Table,
    camera: Option<Point3<f64>>,
    grasp_camera: Option<Point3<f64>>,
}

impl PlaceSide {
    /// The planner's scene for a pick of `object` with this place side. The
    /// pick camera (the grasp cloud's) saw the object too: its origin
    /// carves the object's guessed back (completed about a round object's
    /// axis, or mirrored).
    fn scene(&self, object: Vec<Point3<f64>>) -> Scene {
        Scene {
            object,
            place: self.place.clone(),
            grasp: self.grasp.clone(),
            table: self.table,
            camera: self.camera,
            grasp_camera: self.grasp_camera,
            object_camera: self.grasp_camera,
            place_labels: self.place_labels.clone(),
        }
    }
}

/// `camera` saw both clouds unless `grasp_camera` says where the grasp
/// cloud was seen from.
fn place_side(
    place_cloud: &Bound<'_, PyAny>,
    grasp_cloud: Option<Bound<'_, PyAny>>,
    table: &Bound<'_, PyAny>,
    camera: Option<Bound<'_, PyAny>>,
    grasp_camera: Option<Bound<'_, PyAny>>,
    place_labels: Option<Bound<'_, PyAny>>,
) -> PyResult<PlaceSide> {
    let origin =
        |c: Option<Bound<'_, PyAny>>, name: &str| c.map(|c| arrays::fixed::<3>(&c, name).map(Point3::from)).transpose();
    let camera = origin(camera, "camera")?;
    let place = arrays::points(place_cloud, "place_cloud", true)?;
    Ok(PlaceSide {
        place_labels: place_labels.map(|l| arrays::labels(&l, place.len(), "place_labels")).transpose()?,
        place,
        grasp: grasp_cloud.map(|g| arrays::points(&g, "grasp_cloud", true)).transpose()?,
        table: table_of(table)?,
        camera,
        grasp_camera: origin(grasp_camera, "grasp_camera")?.or(camera),
    })
}

/// A persistent placement scene, for several picks and places in a row:
/// its place SDF is built at the first `Planner.plan_in` and then reused,
/// and `placed` adds an executed placement to it incrementally (no
/// rebuild), as the daemon's stored scenes do.
#[pyclass(module = "jpp._jpp", name = "Scene", frozen)]
pub struct PlaceScene {
    state: Mutex<SceneState>,
}

struct SceneState {
    /// The clouds, the table and the cameras, as the place cloud was seen.
    side: PlaceSide,
    /// The placements' points (world), in order. They join the model by
    /// `add_placed`, whether it is built before them or after (then by
    /// `build_with_placed`), so the order of plans and placements does not
    /// change it.
    placed: Vec<Vec<Point3<f64>>>,
    /// The planner's model of the scene, once built (its pick side is replaced per plan).
    model: Option<core::SceneModel>,
}

impl PlaceScene {
    fn lock(&self) -> std::sync::MutexGuard<'_, SceneState> {
        self.state.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

#[pymethods]
impl PlaceScene {
    /// The place scene's cloud ((N, 3), world), its `table`, and optionally
    /// the clutter at the pick (`grasp_cloud`), the camera origin of the
    /// clouds (`camera`) and, if another camera saw the grasp cloud, its
    /// origin (`grasp_camera`), and an instance label per point of the
    /// place cloud (`place_labels`, as for `Planner.plan`).
    #[new]
    #[pyo3(signature = (place_cloud, table, grasp_cloud=None, camera=None, grasp_camera=None, place_labels=None))]
    fn new(
        place_cloud: &Bound<'_, PyAny>,
        table: &Bound<'_, PyAny>,
        grasp_cloud: Option<Bound<'_, PyAny>>,
        camera: Option<Bound<'_, PyAny>>,
        grasp_camera: Option<Bound<'_, PyAny>>,
        place_labels: Option<Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let side = place_side(place_cloud, grasp_cloud, table, camera, grasp_camera, place_labels)?;
        let state = SceneState { side, placed: Vec::new(), model: None };
        Ok(Self { state: Mutex::new(state) })
    }

    /// An executed placement: `object_cloud` (as seen at the pick) moved by
    /// `place_transform` (4×4, e.g. `plan.place_transform`) joins the place
    /// scene; a built SDF is updated, not rebuilt. Its points within 1 cm of
    /// the table top are table (the planner's plane band); a placement with
    /// no point above that raises InvalidInputError (another frame or units?).
    fn placed(
        &self,
        py: Python<'_>,
        object_cloud: &Bound<'_, PyAny>,
        place_transform: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let x = arrays::isometry(place_transform, "place_transform")?;
        let moved: Vec<Point3<f64>> =
            arrays::points(object_cloud, "object_cloud", true)?.iter().map(|p| x * p).collect();
        py.detach(|| {
            let mut st = self.lock();
            match &mut st.model {
                Some(m) => m.add_placed(&moved)?,
                // No model yet: checked now, as a model would check it, not
                // at the first plan (where a placement in the wrong units
                // would fail every plan in the scene).
                None => {
                    let placed: Vec<&[Point3<f64>]> =
                        st.placed.iter().map(Vec::as_slice).chain([moved.as_slice()]).collect();
                    core::check_place_span(&st.side.scene(vec![]), &placed, &PlannerOptions::default().scene)?;
                }
            }
            st.placed.push(moved);
            Ok(())
        })
        .map_err(to_py)
    }

    /// Points of the place cloud, placed objects included.
    #[getter]
    fn place_points(&self) -> usize {
        let st = self.lock();
        st.side.place.len() + st.placed.iter().map(Vec::len).sum::<usize>()
    }

    /// Placements added with `placed`.
    #[getter]
    fn placed_objects(&self) -> usize {
        self.lock().placed.len()
    }

    /// Whether the place SDF is built (at the first plan).
    #[getter]
    fn sdf_built(&self) -> bool {
        self.lock().model.is_some()
    }

    /// The table.
    #[getter]
    fn table(&self) -> Table {
        Table { inner: self.lock().side.table }
    }
}

/// The joint pick-and-place planner: a robot with its hand and the grasp
/// networks, reused across plans (thread-safe; the GIL is released while
/// planning).
#[pyclass(module = "jpp._jpp", frozen)]
pub struct Planner {
    inner: Arc<core::Planner>,
}

/// Runs `work` on a thread of its own, without the GIL, while this thread
/// checks for signals every 100 ms: Ctrl-C raises `KeyboardInterrupt` at
/// once. The abandoned work then finishes in the background and its result
/// is dropped (a plan has no side effects, but for a `Scene`'s first plan,
/// which still caches the SDF it built). Python raises for Ctrl-C only where
/// it installed its SIGINT handler: a process that a non-interactive shell
/// starts in the background (`python3 x.py &`) inherits SIGINT ignored, and
/// there no signal reaches this loop.
///
/// With `own_pool` (a plan whose cost is Python code), the work's parallel
/// parts run on a rayon pool of their own, not the process's global one:
/// each call of the cost takes the GIL on a worker thread, and with every
/// global worker waiting for it (or in Python code that waits on another
/// thread), any other call that needs the global pool (`Sdf.occupied_voxels`,
/// another `Sdf`'s build) would wait for them, and would never finish if it
/// held the GIL, nor would the cost.
fn interruptible<T: Send + 'static>(
    py: Python<'_>,
    own_pool: bool,
    work: impl FnOnce() -> T + Send + 'static,
) -> PyResult<T> {
    let cannot = |what: &str, e: &dyn std::fmt::Display| {
        crate::errors::JppError::new_err(format!("cannot start the planning {what}: {e}"))
    };
    let pool = own_pool
        .then(|| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(rayon::current_num_threads())
                .thread_name(|i| format!("jpp-plan-{i}"))
                .build()
                .map_err(|e| cannot("threads", &e))
        })
        .transpose()?;
    // flume's receiver can be waited on from the detached closure (std's is not Sync).
    let (tx, rx) = flume::bounded(1);
    std::thread::Builder::new()
        .name("jpp-plan".into())
        .spawn(move || {
            let _ = tx.send(match pool {
                Some(pool) => pool.install(work),
                None => work(),
            });
        })
        .map_err(|e| cannot("thread", &e))?;
    loop {
        match py.detach(|| rx.recv_timeout(Duration::from_millis(100))) {
            Ok(v) => return Ok(v),
            Err(flume::RecvTimeoutError::Timeout) => py.check_signals()?,
            Err(flume::RecvTimeoutError::Disconnected) => {
                return Err(crate::errors::JppError::new_err(
                    "the planning thread panicked (a bug in jpp: please report it with the inputs)",
                ));
            }
        }
    }
}

/// The objective's weights a request may set: −grasp_weight·ln F −
/// place_weight·ln L (None keeps the planner's defaults, 1 and 0.5).
#[derive(Clone, Copy)]
struct Weights {
    grasp: Option<f64>,
    place: Option<f64>,
}

/// A request's planner kind, task, Python cost (if any) and options.
type Request = (PlannerKind, core::Task, Option<Arc<PyCost>>, PlannerOptions);

impl Planner {
    #[allow(clippy::too_many_arguments)]
    fn request(
        &self,
        planner: &str,
        task: &Bound<'_, PyAny>,
        seed: i128,
        deadline: Option<f64>,
        plan_motion: bool,
        start: Option<Bound<'_, PyAny>>,
        weights: Weights,
    ) -> PyResult<Request> {
        let kind: PlannerKind = planner.parse().map_err(invalid)?;
        let (task, py_cost) = task_of(task)?;
        let deadline = match deadline {
            Some(d) if d.is_finite() && d > 0.0 => Some(
                Duration::try_from_secs_f64(d).map_err(|_| invalid(format!("deadline is too large: {d} seconds")))?,
            ),
            Some(d) => return Err(invalid(format!("deadline must be > 0 seconds, got {d}"))),
            None => None,
        };
        let start = start.map(|s| arrays::vector(&s, Some(self.inner.robot().dof()), "start")).transpose()?;
        let seed = crate::errors::whole(seed, "seed")?;
        let mut opts = PlannerOptions { seed, deadline, plan_motion, start, ..PlannerOptions::default() };
        for (name, given, field) in [
            ("grasp_weight", weights.grasp, &mut opts.grasp_weight),
            ("place_weight", weights.place, &mut opts.place_weight),
        ] {
            match given {
                Some(w) if w.is_finite() && w >= 0.0 => *field = w,
                Some(w) => return Err(invalid(format!("{name} must be finite and ≥ 0, got {w}"))),
                None => {}
            }
        }
        Ok((kind, task, py_cost, opts))
    }

    /// The plan, or the Python cost's error, or the planner's.
    fn finish(
        &self,
        py: Python<'_>,
        result: jpp_core::Result<core::Plan>,
        py_cost: Option<Arc<PyCost>>,
    ) -> PyResult<Plan> {
        if let Some(e) = py_cost.as_ref().and_then(|c| c.lock().take()) {
            let err = CostError::new_err(format!("the placement cost raised: {}", e.value(py)));
            err.set_cause(py, Some(e));
            return Err(err);
        }
        Ok(Plan::new(result.map_err(to_py)?, self.inner.robot().dof()))
    }
}

#[pymethods]
impl Planner {
    /// `robot`: a URDF path (default: the bundled iiwa 7 with its hand);
    /// `links`: its part names, a dict with keys `base`, `palm`,
    /// `fingertips`, `preshape_joint` (default: the bundled robot's);
    /// `base`: the robot base in the world (4×4, default identity);
    /// `grasp_model`: a folder with the grasp networks (default: the
    /// shipped ones, built in); `package_dirs`: where the URDF's
    /// `package://` URIs are looked up.
    #[new]
    #[pyo3(signature = (robot=None, grasp_model=None, base=None, links=None, package_dirs=Vec::new()))]
    fn new(
        py: Python<'_>,
        robot: Option<PathBuf>,
        grasp_model: Option<PathBuf>,
        base: Option<Bound<'_, PyAny>>,
        links: Option<Bound<'_, PyDict>>,
        package_dirs: Vec<PathBuf>,
    ) -> PyResult<Self> {
        let base = base.map(|b| arrays::isometry(&b, "base")).transpose()?.unwrap_or_else(Isometry3::identity);
        let mut names = RobotLinks::default();
        let custom_links = links.is_some();
        if let Some(d) = links {
            for (k, v) in d.iter() {
                let key: String = k.extract()?;
                match key.as_str() {
                    "base" => names.base = v.extract()?,
                    "palm" => names.palm = v.extract()?,
                    "fingertips" => names.fingertips = v.extract()?,
                    "preshape_joint" => names.preshape_joint = v.extract()?,
                    other => {
                        return Err(invalid(format!(
                            "unknown links key '{other}': expected base, palm, fingertips, preshape_joint"
                        )));
                    }
                }
            }
        }
        let inner = py
            .detach(|| -> jpp_core::Result<core::Planner> {
                let robot = match &robot {
                    Some(path) => HandArm::new(&RobotModel::from_urdf_file(path, &package_dirs)?, &names, base)?,
                    None if custom_links => {
                        return Err(jpp_core::Error::InvalidInput(
                            "links without robot: give the URDF path the link names belong to".into(),
                        ));
                    }
                    None => HandArm::bundled(base)?,
                };
                let model = match &grasp_model {
                    Some(dir) => GraspModel::load(dir)?,
                    None => GraspModel::bundled()?,
                };
                Ok(core::Planner::new(robot, Arc::new(model)))
            })
            .map_err(to_py)?;
        Ok(Self { inner: Arc::new(inner) })
    }

    /// Plans a pick of `object_cloud` and its placement for `task`.
    ///
    /// Clouds are (N, 3) arrays in the world frame (metres): the segmented
    /// object, the placement scene (`place_cloud`) and, optionally, the
    /// clutter around the object at the pick (`grasp_cloud`). `table` is a
    /// `Table` (or `(x0, y0, x1, y1, z)`), `task` one of `TargetPose`,
    /// `Pack`, `Stack`, `Inline` or a `CustomCost`; `planner` is `"joint"`,
    /// `"sequential"` or `"sampling"`. `camera` (x, y, z) is where the
    /// clouds were seen from, if known; `grasp_camera`, where the grasp
    /// cloud and the object were, if another camera saw them (the object's
    /// guessed back, completed about a round object's axis or mirrored,
    /// then loses what that camera saw through).
    /// `place_labels`, one whole number per point of `place_cloud`, is an
    /// instance segmentation of it (the same label for one object's
    /// points): the fill of the clutter's hidden parts then keeps to each
    /// object's own shadow. The same `seed` gives the same plan.
    /// `grasp_weight` and `place_weight` weigh the objective's two terms,
    /// −w_g ln P(grasp) − w_p ln L(placement) (default 1 and 0.5; the
    /// paper's are 1 and 1; a higher `place_weight` buys placements nearer
    /// the task's optimum with grasps less likely to hold).
    /// A plan that is infeasible, unreachable or without a path is returned
    /// with that `status` and a `reason`; bad input raises.
    #[pyo3(signature = (object_cloud, place_cloud, grasp_cloud=None, *, table, task, planner="joint", camera=None, grasp_camera=None, place_labels=None, seed=0, deadline=None, plan_motion=true, start=None, grasp_weight=None, place_weight=None))]
    #[allow(clippy::too_many_arguments)]
    fn plan(
        &self,
        py: Python<'_>,
        object_cloud: &Bound<'_, PyAny>,
        place_cloud: &Bound<'_, PyAny>,
        grasp_cloud: Option<Bound<'_, PyAny>>,
        table: &Bound<'_, PyAny>,
        task: &Bound<'_, PyAny>,
        planner: &str,
        camera: Option<Bound<'_, PyAny>>,
        grasp_camera: Option<Bound<'_, PyAny>>,
        place_labels: Option<Bound<'_, PyAny>>,
        seed: i128,
        deadline: Option<f64>,
        plan_motion: bool,
        start: Option<Bound<'_, PyAny>>,
        grasp_weight: Option<f64>,
        place_weight: Option<f64>,
    ) -> PyResult<Plan> {
        let weights = Weights { grasp: grasp_weight, place: place_weight };
        let (kind, task, py_cost, opts) = self.request(planner, task, seed, deadline, plan_motion, start, weights)?;
        let object = arrays::points(object_cloud, "object_cloud", true)?;
        let scene = place_side(place_cloud, grasp_cloud, table, camera, grasp_camera, place_labels)?.scene(object);
        let planner = self.inner.clone();
        let result = interruptible(py, py_cost.is_some(), move || planner.plan(&scene, &task, kind, &opts))?;
        self.finish(py, result, py_cost)
    }

    /// Plans a pick of `object_cloud` and its placement in a persistent
    /// `Scene`: the first plan builds the scene's place SDF, later ones
    /// reuse it (with the placements added since). Arguments and results as
    /// for `plan`.
    #[pyo3(signature = (scene, object_cloud, *, task, planner="joint", seed=0, deadline=None, plan_motion=true, start=None, grasp_weight=None, place_weight=None))]
    #[allow(clippy::too_many_arguments)]
    fn plan_in(
        &self,
        py: Python<'_>,
        scene: &Bound<'_, PlaceScene>,
        object_cloud: &Bound<'_, PyAny>,
        task: &Bound<'_, PyAny>,
        planner: &str,
        seed: i128,
        deadline: Option<f64>,
        plan_motion: bool,
        start: Option<Bound<'_, PyAny>>,
        grasp_weight: Option<f64>,
        place_weight: Option<f64>,
    ) -> PyResult<Plan> {
        let weights = Weights { grasp: grasp_weight, place: place_weight };
        let (kind, task, py_cost, opts) = self.request(planner, task, seed, deadline, plan_motion, start, weights)?;
        let object = arrays::points(object_cloud, "object_cloud", true)?;
        let scene = scene.clone().unbind();
        let planner = self.inner.clone();
        let result = interruptible(py, py_cost.is_some(), move || -> jpp_core::Result<core::Plan> {
            let started = std::time::Instant::now();
            let scene = scene.get();
            // The scene's lock is held for the model only, not the plan.
            let model = {
                let mut st = scene.lock();
                let request = st.side.scene(object);
                match &st.model {
                    Some(m) => {
                        let mut m = m.clone();
                        m.replace_pick(&request)?;
                        m
                    }
                    None => {
                        let m = core::SceneModel::build_with_placed(&request, &st.placed, &opts.scene)?;
                        st.model = Some(m.clone());
                        m
                    }
                }
            };
            planner.plan_in(model, &task, kind, &opts, started)
        })?;
        self.finish(py, result, py_cost)
    }

    /// Arm joints of the robot (7 for the bundled iiwa).
    #[getter]
    fn dof(&self) -> usize {
        self.inner.robot().dof()
    }

    /// The arm's configuration that motions start from by default.
    #[getter]
    fn home<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arrays::array1(py, &self.inner.robot().home)
    }

    /// Palm pose (4×4, world) at arm joints `q`.
    fn palm_pose<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        let q = arrays::vector(q, Some(self.inner.robot().dof()), "q")?;
        Ok(arrays::matrix(py, &self.inner.robot().palm(&q).map_err(to_py)?))
    }
}
