//! The daemon's requests, without the transport: persistent scenes and
//! planning. [`Service`] is what the Zenoh queryables, `jpp replay` and the
//! tests call.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use jpp_core::planner::{Plan, Planner, PlannerKind, PlannerOptions, Scene, SceneModel, Table, check_place_span};
use nalgebra::Point3;

use crate::api::{self, ApiError, pb};

/// How the service plans.
#[derive(Clone, Debug)]
pub struct ServiceOptions {
    /// Deadline of a request that sets none.
    pub default_deadline: Duration,
    /// Planner of a request that names none.
    pub default_planner: PlannerKind,
    /// Scenes are evicted above this many bytes (estimated).
    pub scene_memory_limit: u64,
    /// The planner's options (seed, deadline, start and motion are set per request).
    pub planner: PlannerOptions,
}

impl Default for ServiceOptions {
    fn default() -> Self {
        Self {
            default_deadline: Duration::from_secs(30),
            default_planner: PlannerKind::Joint,
            scene_memory_limit: 1 << 30,
            planner: PlannerOptions::default(),
        }
    }
}

/// A persistent scene.
#[derive(Clone, Default)]
struct StoredScene {
    table: Option<Table>,
    /// Camera origins of the place and the grasp cloud.
    camera: Option<Point3<f64>>,
    grasp_camera: Option<Point3<f64>>,
    place: Vec<Point3<f64>>,
    /// The place cloud's instance labels, if it came with them.
    place_labels: Option<Vec<u32>>,
    grasp: Option<Vec<Point3<f64>>>,
    /// Placed objects' points (world), in the order they were reported.
    placed: Vec<Vec<Point3<f64>>>,
    /// The scene model with its place SDF, once a plan has built it
    /// (shared: a copy of the scene taken under the lock copies no SDF).
    model: Option<Arc<SceneModel>>,
    /// Set from the service's clock by every change (never reused, not
    /// even by a scene deleted and made again under the same id), so a
    /// model built outside the lock is kept only if the scene did not
    /// change meanwhile.
    version: u64,
    /// When it was last used, for eviction.
    used: u64,
}

impl StoredScene {
    fn memory(&self) -> u64 {
        let points = self.place.len()
            + self.grasp.as_ref().map_or(0, Vec::len)
            + self.placed.iter().map(Vec::len).sum::<usize>();
        // 24 bytes a stored point; the SDF keeps a distance, a gradient, a
        // count and scratch per voxel (about 32 bytes), the model its own
        // copies of the clutter points.
        let sdf = self.model.as_ref().map_or(0, |m| {
            m.place_sdf.as_ref().map_or(0, |s| 32 * s.grid().len())
                + m.grasp_sdf.as_ref().map_or(0, |s| 32 * s.grid().len())
                + 24 * (m.clutter.len() + m.grasp_clutter.len())
        });
        (24 * points + sdf) as u64
    }

    fn info(&self, id: &str) -> pb::SceneInfo {
        pb::SceneInfo {
            scene_id: id.to_string(),
            place_points: (self.place.len() + self.placed.iter().map(Vec::len).sum::<usize>()) as u64,
            grasp_points: self.grasp.as_ref().map_or(0, Vec::len) as u64,
            placed_objects: self.placed.len() as u32,
            table: self.table.as_ref().map(api::table_message),
            sdf_built: self.model.is_some(),
            memory_bytes: self.memory(),
            deleted: false,
        }
    }

    /// Checks the stored placements and `extra` against the scene's table
    /// and grid limit as a model built now would (`check_place_span`):
    /// for a scene with no model yet, where nothing else judges them
    /// before the first plan, which they would fail.
    fn check_placed(&self, extra: &[Point3<f64>], opts: &jpp_core::planner::SceneOptions) -> Result<(), ApiError> {
        let placed: Vec<&[Point3<f64>]> = self.placed.iter().map(Vec::as_slice).chain([extra]).collect();
        Ok(check_place_span(&self.scene(vec![], None)?, &placed, opts)?)
    }

    /// The scene as its place cloud was seen, for `object`: the placed
    /// objects are not in it (they join the model by `add_placed`).
    fn scene(&self, object: Vec<Point3<f64>>, object_camera: Option<Point3<f64>>) -> Result<Scene, ApiError> {
        let table = self.table.ok_or_else(|| ApiError::invalid("the scene has no table: send a set_table op first"))?;
        Ok(Scene {
            object,
            place: self.place.clone(),
            grasp: self.grasp.clone(),
            table,
            camera: self.camera,
            grasp_camera: self.grasp_camera,
            object_camera,
            place_labels: self.place_labels.clone(),
        })
    }
}

/// Drops the points of `cloud` within `r` of a point of `object`: each
/// point is compared with the object's points in its own and the 26
/// neighbouring cells of side `r` only (a hash of the object's points), not
/// with all of them.
fn keep_farther_than(cloud: &mut Vec<Point3<f64>>, object: &[Point3<f64>], r: f64) {
    // Cells a little wider than `r`, so that rounding cannot put two points
    // `r` apart two cells apart. Saturating casts: far-out points share the
    // last cell, which only costs comparisons.
    let side = r * (1.0 + 1e-9);
    let cell = |p: &Point3<f64>| [p.x, p.y, p.z].map(|v| (v / side).floor() as i64);
    let mut cells: HashMap<[i64; 3], Vec<Point3<f64>>> = HashMap::new();
    for o in object {
        cells.entry(cell(o)).or_default().push(*o);
    }
    cloud.retain(|q| {
        let c = cell(q);
        let near = (-1..=1).flat_map(|i| (-1..=1).flat_map(move |j| (-1..=1).map(move |k| [i, j, k])));
        !near.into_iter().any(|[i, j, k]| {
            let key = [c[0].saturating_add(i), c[1].saturating_add(j), c[2].saturating_add(k)];
            cells.get(&key).is_some_and(|os| os.iter().any(|o| (o - q).norm_squared() <= r * r))
        })
    });
}

/// Requests answered, for the status.
#[derive(Default)]
struct Counters {
    served: u64,
    rejected: u64,
}

/// The daemon's state and requests.
pub struct Service {
    planner: Arc<Planner>,
    opts: ServiceOptions,
    daemon_id: String,
    /// Held only to read or swap a scene, never while one is worked on, so
    /// that a status query or a plan does not wait for a slow update.
    scenes: Mutex<HashMap<String, StoredScene>>,
    /// Held for a whole update: updates apply one at a time, each to the
    /// scene the one before left.
    updating: Mutex<()>,
    /// Updates processed (applied or refused), counted under the scenes'
    /// lock when one is swapped in, so that a plan reads, with its scene,
    /// how many it saw (`Diagnostics::scene_updates`).
    updates: AtomicU64,
    clock: AtomicU64,
    counters: Mutex<Counters>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic in one request must not take the daemon down with it.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// A response's status from a result.
fn status_of<T>(r: &Result<T, ApiError>) -> pb::RpcStatus {
    match r {
        Ok(_) => api::ok(),
        Err(e) => e.status(),
    }
}

impl Service {
    /// A service planning with `planner`; `daemon_id` names it in replies.
    pub fn new(planner: Arc<Planner>, opts: ServiceOptions, daemon_id: impl Into<String>) -> Self {
        Self {
            planner,
            opts,
            daemon_id: daemon_id.into(),
            scenes: Mutex::new(HashMap::new()),
            updating: Mutex::new(()),
            updates: 0.into(),
            clock: 0.into(),
            counters: Mutex::new(Counters::default()),
        }
    }

    /// The id in this service's replies.
    pub fn daemon_id(&self) -> &str {
        &self.daemon_id
    }

    /// The planner.
    pub fn planner(&self) -> &Planner {
        &self.planner
    }

    /// The options.
    pub fn options(&self) -> &ServiceOptions {
        &self.opts
    }

    fn tick(&self) -> u64 {
        self.clock.fetch_add(1, Ordering::Relaxed) + 1
    }

    /// Counts a request answered without running it (busy, cancelled).
    pub fn count_rejected(&self) {
        lock(&self.counters).rejected += 1;
    }

    /// `UpdateScene`: every op is applied to a copy, which replaces the
    /// stored scene only if all succeed. A panic (a bug) is answered
    /// INTERNAL and changes nothing. Every update is counted, applied or
    /// not, and the response says its number.
    pub fn update_scene(&self, req: &pb::SceneUpdate) -> pb::SceneUpdateResponse {
        let _one_at_a_time = lock(&self.updating);
        let r =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.apply_update(req))).unwrap_or_else(|_| {
                Err(ApiError {
                    code: pb::Code::Internal,
                    message: "the scene update panicked (a bug: please report it with the log)".into(),
                })
            });
        // A refused update changed nothing: when it is counted does not
        // matter. An applied one was counted as it was swapped in.
        if r.is_err() {
            self.updates.fetch_add(1, Ordering::SeqCst);
        }
        let number = self.updates.load(Ordering::SeqCst);
        lock(&self.counters).served += 1;
        pb::SceneUpdateResponse {
            status: Some(status_of(&r)),
            scene: r.ok(),
            daemon_id: self.daemon_id.clone(),
            scene_updates: Some(number),
        }
    }

    fn apply_update(&self, req: &pb::SceneUpdate) -> Result<pb::SceneInfo, ApiError> {
        use pb::scene_op::Op;
        let id = req.scene_id.as_str();
        if id.is_empty() {
            return Err(ApiError::invalid("scene_id is empty"));
        }
        // The ops work on a copy, outside the scenes' lock; the result is
        // swapped in at the end (or nothing, on an error).
        let stored = lock(&self.scenes).get(id).cloned();
        // An update without ops reads a scene's info; it makes no scene
        // (a mistyped id would otherwise name an empty one).
        if stored.is_none() && req.ops.is_empty() {
            return Err(ApiError {
                code: pb::Code::NotFound,
                message: format!("no scene '{id}' (and no ops to make it)"),
            });
        }
        let mut s = stored.unwrap_or_default();
        let mut deleted = false;
        for (i, op) in req.ops.iter().enumerate() {
            let at = |e: ApiError| ApiError { message: format!("op {i}: {}", e.message), ..e };
            match op.op.as_ref().ok_or_else(|| at(ApiError::invalid("empty op")))? {
                Op::SetCloud(c) => {
                    let cloud = c.cloud.as_ref().ok_or_else(|| at(ApiError::invalid("set_cloud without a cloud")))?;
                    match pb::CloudRole::try_from(c.role) {
                        Ok(pb::CloudRole::Place) => {
                            s.place = api::cloud_points(cloud, "place").map_err(at)?;
                            s.place_labels = api::cloud_labels(cloud, "place").map_err(at)?;
                            s.camera = api::camera_origin(cloud).map_err(at)?;
                            s.placed.clear();
                        }
                        Ok(pb::CloudRole::Grasp) => {
                            s.grasp = Some(api::cloud_points(cloud, "grasp").map_err(at)?);
                            s.grasp_camera = api::camera_origin(cloud).map_err(at)?;
                        }
                        _ => {
                            return Err(at(ApiError::invalid(format!(
                                "set_cloud: role {} is not place or grasp",
                                c.role
                            ))));
                        }
                    }
                    s.model = None;
                }
                Op::SetTable(t) => {
                    s.table = Some(api::table_from(t).map_err(at)?);
                    s.model = None;
                    // Placements stored before there was a table (or for
                    // another one) are judged against this one now, not at
                    // the first plan, which they would fail.
                    if !s.placed.is_empty() {
                        s.check_placed(&[], &self.opts.planner.scene).map_err(at)?;
                    }
                }
                Op::Placed(p) => {
                    let cloud = p.object.as_ref().ok_or_else(|| at(ApiError::invalid("placed without an object")))?;
                    let object = api::cloud_points(cloud, "placed object").map_err(at)?;
                    let x = api::pose_from(p.place_transform.as_ref(), "place_transform").map_err(at)?;
                    let moved: Vec<Point3<f64>> = object.iter().map(|q| x * q).collect();
                    match (&mut s.model, s.table) {
                        (Some(m), _) => Arc::make_mut(m).add_placed(&moved).map_err(|e| at(e.into()))?,
                        // No model yet: checked now, as a model would check
                        // it, not at the first plan (where a placement in
                        // the wrong units would fail every plan in the scene).
                        (None, Some(_)) => s.check_placed(&moved, &self.opts.planner.scene).map_err(at)?,
                        (None, None) => {}
                    }
                    s.placed.push(moved);
                }
                Op::Picked(p) => {
                    let cloud = p.object.as_ref().ok_or_else(|| at(ApiError::invalid("picked without an object")))?;
                    let object = api::cloud_points(cloud, "picked object").map_err(at)?;
                    let r = if p.radius == 0.0 { 0.01 } else { p.radius };
                    if !(r.is_finite() && r > 0.0) {
                        return Err(at(ApiError::invalid(format!("picked: radius must be ≥ 0 and finite, got {r}"))));
                    }
                    if let Some(g) = &mut s.grasp {
                        keep_farther_than(g, &object, r);
                    }
                }
                // What follows a delete in the same update starts a new scene.
                Op::Delete(true) => {
                    s = StoredScene::default();
                    deleted = true;
                }
                Op::Delete(false) => {}
            }
            if !matches!(op.op, Some(Op::Delete(_))) {
                deleted = false;
            }
        }
        let mut scenes = lock(&self.scenes);
        self.updates.fetch_add(1, Ordering::SeqCst);
        if deleted {
            let mut info = s.info(id);
            info.deleted = true;
            scenes.remove(id);
            return Ok(info);
        }
        s.version = self.tick();
        s.used = s.version;
        let info = s.info(id);
        scenes.insert(id.to_string(), s);
        self.evict(&mut scenes, id);
        Ok(info)
    }

    /// Evicts least recently used scenes (never `keep`) above the limit.
    fn evict(&self, scenes: &mut HashMap<String, StoredScene>, keep: &str) {
        loop {
            let total: u64 = scenes.values().map(StoredScene::memory).sum();
            if total <= self.opts.scene_memory_limit {
                return;
            }
            let oldest = scenes.iter().filter(|(k, _)| k.as_str() != keep).min_by_key(|(_, s)| s.used);
            match oldest.map(|(k, _)| k.clone()) {
                Some(k) => {
                    scenes.remove(&k);
                }
                None => return,
            }
        }
    }

    /// `Plan`, for a request that arrived at `received`.
    pub fn plan(&self, req: &pb::PlanRequest, received: Instant) -> pb::PlanResponse {
        let mut diag = pb::Diagnostics { queue_seconds: received.elapsed().as_secs_f64(), ..Default::default() };
        let r = self.try_plan(req, received, &mut diag);
        lock(&self.counters).served += 1;
        pb::PlanResponse {
            status: Some(status_of(&r)),
            request_id: req.request_id.clone(),
            plan: r.ok().map(|p| api::plan_message(&p)),
            diagnostics: Some(diag),
            daemon_id: self.daemon_id.clone(),
        }
    }

    /// The deadline of a request.
    pub fn deadline(&self, req: &pb::PlanRequest) -> Result<Duration, ApiError> {
        match req.deadline_s {
            0.0 => Ok(self.opts.default_deadline),
            d if d.is_finite() && d > 0.0 => {
                Duration::try_from_secs_f64(d).map_err(|_| ApiError::invalid(format!("deadline_s is too large: {d} s")))
            }
            d => Err(ApiError::invalid(format!("deadline_s must be ≥ 0, got {d}"))),
        }
    }

    fn try_plan(&self, req: &pb::PlanRequest, received: Instant, diag: &mut pb::Diagnostics) -> Result<Plan, ApiError> {
        let deadline = self.deadline(req)?;
        let kind = api::kind_from(req.planner, self.opts.default_planner)?;
        let task = api::task_from(req.task.as_ref())?;
        let mut opts = self.opts.planner.clone();
        opts.seed = req.seed;
        opts.deadline = Some(deadline);
        opts.plan_motion = !req.skip_motion;
        opts.start = (!req.start.is_empty()).then(|| req.start.clone());
        if let Some(q) = &opts.start {
            let n = self.planner.robot().home.len();
            if q.len() != n || !q.iter().all(|v| v.is_finite()) {
                return Err(ApiError::invalid(format!("start must be {n} finite joint values, got {}", q.len())));
            }
        }
        let t_scene = Instant::now();
        let (model, cached) = self.counted_model(req, &opts, &mut diag.scene_updates)?;
        diag.scene_cached = cached;
        diag.scene_seconds = t_scene.elapsed().as_secs_f64();
        let t_plan = Instant::now();
        let plan = self.planner.plan_in(model, &task, kind, &opts, received)?;
        diag.plan_seconds = t_plan.elapsed().as_secs_f64();
        Ok(plan)
    }

    /// The scene model a plan request names: built from its inline scene,
    /// or the stored scene's (cached) model with the request's object as
    /// the pick side. The object cloud's `camera_origin` becomes
    /// [`Scene::object_camera`], which carves the object's mirrored back.
    /// `true` with a cached model.
    #[cfg(test)]
    fn request_model(&self, req: &pb::PlanRequest, opts: &PlannerOptions) -> Result<(SceneModel, bool), ApiError> {
        self.counted_model(req, opts, &mut None)
    }

    /// [`request_model`](Self::request_model), with `seen` set to the
    /// scene updates processed when it took its scene (also when it then
    /// fails: a plan that found no scene saw that many).
    fn counted_model(
        &self,
        req: &pb::PlanRequest,
        opts: &PlannerOptions,
        seen: &mut Option<u64>,
    ) -> Result<(SceneModel, bool), ApiError> {
        use pb::plan_request::Scene as Src;
        let object = req.object.as_ref().ok_or_else(|| ApiError::invalid("the request has no object cloud"))?;
        let object_camera = api::camera_origin(object)?;
        let object = api::cloud_points(object, "object")?;
        match req.scene.as_ref().ok_or_else(|| ApiError::invalid("the request names no scene"))? {
            Src::InlineScene(s) => {
                let place = s.place.as_ref().ok_or_else(|| ApiError::invalid("inline scene without a place cloud"))?;
                let table = s.table.as_ref().ok_or_else(|| ApiError::invalid("inline scene without a table"))?;
                let scene = Scene {
                    object,
                    place: api::cloud_points(place, "place")?,
                    grasp: s.grasp.as_ref().map(|g| api::cloud_points(g, "grasp")).transpose()?,
                    table: api::table_from(table)?,
                    camera: api::camera_origin(place)?,
                    grasp_camera: s.grasp.as_ref().map(api::camera_origin).transpose()?.flatten(),
                    place_labels: api::cloud_labels(place, "place")?,
                    object_camera,
                };
                *seen = Some(self.updates.load(Ordering::SeqCst));
                Ok((SceneModel::build(&scene, &opts.scene)?, false))
            }
            Src::SceneId(id) => self.scene_model(id, object, object_camera, opts, seen),
        }
    }

    /// A scene model for `object` in stored scene `id`: the cached place SDF
    /// with the pick side replaced, or a fresh build that is then cached.
    fn scene_model(
        &self,
        id: &str,
        object: Vec<Point3<f64>>,
        object_camera: Option<Point3<f64>>,
        opts: &PlannerOptions,
        seen: &mut Option<u64>,
    ) -> Result<(SceneModel, bool), ApiError> {
        let (stored, version) = {
            let mut scenes = lock(&self.scenes);
            *seen = Some(self.updates.load(Ordering::SeqCst));
            let s = scenes
                .get_mut(id)
                .ok_or_else(|| ApiError { code: pb::Code::NotFound, message: format!("no scene '{id}'") })?;
            s.used = self.tick();
            (s.clone(), s.version)
        };
        let scene = stored.scene(object, object_camera)?;
        if let Some(m) = stored.model {
            let mut m = Arc::unwrap_or_clone(m);
            m.replace_pick(&scene)?;
            return Ok((m, true));
        }
        // The placements join as they would have joined a model built before them.
        let model = SceneModel::build_with_placed(&scene, &stored.placed, &opts.scene)?;
        let mut scenes = lock(&self.scenes);
        if let Some(s) = scenes.get_mut(id)
            && s.version == version
        {
            s.model = Some(Arc::new(model.clone()));
        }
        self.evict(&mut scenes, id);
        Ok((model, false))
    }

    /// `GetStatus`, less the transport's fields (workers, queue, log).
    pub fn status(&self) -> pb::ServiceStatus {
        let scenes = lock(&self.scenes);
        let mut infos: Vec<pb::SceneInfo> = scenes.iter().map(|(k, s)| s.info(k)).collect();
        infos.sort_by(|a, b| a.scene_id.cmp(&b.scene_id));
        let c = lock(&self.counters);
        pb::ServiceStatus {
            status: Some(api::ok()),
            daemon_id: self.daemon_id.clone(),
            version: env!("CARGO_PKG_VERSION").into(),
            requests_served: c.served,
            requests_rejected: c.rejected,
            scene_memory_bytes: infos.iter().map(|s| s.memory_bytes).sum(),
            scene_memory_limit: self.opts.scene_memory_limit,
            default_deadline_s: self.opts.default_deadline.as_secs_f64(),
            scenes: infos,
            ..Default::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    /// The op that sets the scene's `role` cloud.
    fn set_cloud(role: pb::CloudRole, cloud: pb::PointCloud) -> pb::SceneOp {
        pb::SceneOp { op: Some(pb::scene_op::Op::SetCloud(pb::SetCloud { role: role as i32, cloud: Some(cloud) })) }
    }

    fn update(id: &str, n: usize) -> pb::SceneUpdate {
        let points: Vec<Point3<f64>> = (0..n).map(|i| Point3::new(0.3 + i as f64 * 1e-4, 0.3, 0.05)).collect();
        let op = |op| pb::SceneOp { op: Some(op) };
        pb::SceneUpdate {
            scene_id: id.into(),
            ops: vec![
                op(pb::scene_op::Op::SetTable(pb::Table { min_x: 0.2, min_y: 0.1, max_x: 0.8, max_y: 0.6, z: 0.0 })),
                set_cloud(pb::CloudRole::Place, api::cloud_message(&points, None)),
            ],
        }
    }

    #[test]
    fn scenes_are_evicted_least_recently_used_first_and_delete_works() {
        let planner = Arc::new(Planner::bundled().unwrap());
        // 1000 points are 24 kB: room for two scenes, not three.
        let opts = ServiceOptions { scene_memory_limit: 50_000, ..ServiceOptions::default() };
        let s = Service::new(planner, opts, "t");
        for id in ["a", "b"] {
            assert_eq!(s.update_scene(&update(id, 1000)).status.unwrap().code, 0);
        }
        // Touch "a" so that "b" is the least recently used.
        let touch = pb::SceneUpdate { scene_id: "a".into(), ops: vec![] };
        assert_eq!(s.update_scene(&touch).status.unwrap().code, 0);
        assert_eq!(s.update_scene(&update("c", 1000)).status.unwrap().code, 0);
        let ids: Vec<String> = s.status().scenes.into_iter().map(|i| i.scene_id).collect();
        assert_eq!(ids, ["a", "c"]);
        assert!(s.status().scene_memory_bytes <= 50_000);

        let del = pb::SceneUpdate {
            scene_id: "a".into(),
            ops: vec![pb::SceneOp { op: Some(pb::scene_op::Op::Delete(true)) }],
        };
        let r = s.update_scene(&del);
        assert!(r.scene.unwrap().deleted);
        let ids: Vec<String> = s.status().scenes.into_iter().map(|i| i.scene_id).collect();
        assert_eq!(ids, ["c"]);
        // No ops for a scene that is not there: NOT_FOUND, and no scene made.
        let r = s.update_scene(&pb::SceneUpdate { scene_id: "a".into(), ops: vec![] });
        assert_eq!(r.status.unwrap().code, pb::Code::NotFound as i32);
        assert_eq!(s.status().scenes.len(), 1);
        // An empty id or an empty op is refused.
        assert_eq!(s.update_scene(&update("", 10)).status.unwrap().code, pb::Code::InvalidArgument as i32);
        let empty = pb::SceneUpdate { scene_id: "c".into(), ops: vec![pb::SceneOp { op: None }] };
        assert!(s.update_scene(&empty).status.unwrap().message.contains("op 0: empty op"));
    }

    #[test]
    fn a_pick_removes_the_object_from_the_grasp_cloud() {
        let planner = Arc::new(Planner::bundled().unwrap());
        let s = Service::new(planner, ServiceOptions::default(), "t");
        let near: Vec<Point3<f64>> = (0..10).map(|i| Point3::new(0.5, 0.0, 0.01 * i as f64)).collect();
        let far: Vec<Point3<f64>> = (0..5).map(|i| Point3::new(0.8, 0.2, 0.01 * i as f64)).collect();
        let grasp: Vec<Point3<f64>> = near.iter().chain(&far).copied().collect();
        let op = |op| pb::SceneOp { op: Some(op) };
        let set = pb::SceneUpdate {
            scene_id: "g".into(),
            ops: vec![set_cloud(pb::CloudRole::Grasp, api::cloud_message(&grasp, None))],
        };
        assert_eq!(s.update_scene(&set).scene.unwrap().grasp_points, 15);
        let picked = pb::SceneUpdate {
            scene_id: "g".into(),
            ops: vec![op(pb::scene_op::Op::Picked(pb::Picked {
                object: Some(api::cloud_message(&near[..3], None)),
                radius: 0.015,
            }))],
        };
        // Points within 1.5 cm of the three picked ones (z = 0, 0.01, 0.02): z = 0 … 0.03.
        assert_eq!(s.update_scene(&picked).scene.unwrap().grasp_points, 15 - 4);
        // A radius that is NaN or negative is refused, not taken as 1 cm.
        for radius in [f64::NAN, -0.05, f64::INFINITY] {
            let bad = pb::SceneUpdate {
                scene_id: "g".into(),
                ops: vec![op(pb::scene_op::Op::Picked(pb::Picked {
                    object: Some(api::cloud_message(&far[..1], None)),
                    radius,
                }))],
            };
            let r = s.update_scene(&bad);
            assert_eq!(r.status.as_ref().unwrap().code, pb::Code::InvalidArgument as i32, "{radius}");
            assert!(r.status.unwrap().message.contains("radius"));
        }
        assert_eq!(s.status().scenes[0].grasp_points, 15 - 4, "a refused update changes nothing");
    }

    /// The cell hash of `Picked` against every pair: random points, some on
    /// the cells' boundaries and some far out, at three radii.
    #[test]
    fn a_picks_cell_hash_drops_what_brute_force_drops() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(7);
        let mut next = move || rng.random_range(0.0..1.0);
        for r in [0.005, 0.01, 0.05] {
            let mut point = |scale: f64| {
                let on_grid = next() < 0.2;
                let mut v = [0.0; 3].map(|_| (next() - 0.5) * scale);
                if on_grid {
                    v = v.map(|x| (x / r).round() * r);
                }
                Point3::from(v)
            };
            let object: Vec<Point3<f64>> = (0..300).map(|_| point(0.2)).chain([Point3::new(1e300, 0.0, 0.0)]).collect();
            let cloud: Vec<Point3<f64>> =
                (0..3000).map(|_| point(0.25)).chain([Point3::new(1e300, 0.0, 0.0)]).collect();
            let brute: Vec<Point3<f64>> =
                cloud.iter().filter(|q| object.iter().all(|o| (*o - **q).norm_squared() > r * r)).copied().collect();
            let mut hashed = cloud.clone();
            keep_farther_than(&mut hashed, &object, r);
            assert_eq!(hashed, brute, "r = {r}");
            assert!(brute.len() < cloud.len() && !brute.is_empty(), "r = {r}: {} of {}", brute.len(), cloud.len());
        }
    }

    /// A placement the place SDF could not hold (a transform in
    /// millimetres), or one all under the table top, before any plan has
    /// built the model: refused at once, as it is after one, and the scene
    /// keeps what it had.
    #[test]
    fn a_placement_out_of_any_grid_is_refused_before_the_first_plan_too() {
        let planner = Arc::new(Planner::bundled().unwrap());
        let s = Service::new(planner, ServiceOptions::default(), "t");
        let op = |op| pb::SceneOp { op: Some(op) };
        let table = pb::Table { min_x: 0.3, min_y: -0.3, max_x: 0.7, max_y: 0.3, z: 0.0 };
        let place: Vec<Point3<f64>> = (0..200).map(|i| Point3::new(0.5, -0.1 + 0.001 * i as f64, 0.05)).collect();
        let set = pb::SceneUpdate {
            scene_id: "mm".into(),
            ops: vec![
                op(pb::scene_op::Op::SetTable(table)),
                set_cloud(pb::CloudRole::Place, api::cloud_message(&place, None)),
            ],
        };
        assert_eq!(s.update_scene(&set).status.unwrap().code, pb::Code::Ok as i32);
        let object: Vec<Point3<f64>> = (0..50).map(|i| Point3::new(0.0, 0.0, 0.001 * i as f64)).collect();
        let placed = |x: f64, z: f64| pb::SceneUpdate {
            scene_id: "mm".into(),
            ops: vec![op(pb::scene_op::Op::Placed(pb::Placed {
                object: Some(api::cloud_message(&object, None)),
                place_transform: Some(api::pose_message(&nalgebra::Isometry3::translation(x, 0.1, z))),
            }))],
        };
        // In millimetres; and a metre under the table top (another frame),
        // where none of it would be an obstacle.
        for (bad, says) in [(placed(550.0, 0.02), "max_voxels"), (placed(0.55, -1.0), "above the table's plane band")] {
            let status = s.update_scene(&bad).status.unwrap();
            assert_eq!(status.code, pb::Code::InvalidArgument as i32);
            assert!(status.message.contains(says), "{}", status.message);
            assert_eq!(s.status().scenes[0].placed_objects, 0);
        }
        assert_eq!(s.update_scene(&placed(0.55, 0.02)).scene.unwrap().placed_objects, 1);
        // A table set later, 10 cm above that placement: it is now under
        // the table top, and the new table is refused (the scene keeps its
        // old one) rather than every plan failing on it.
        let raised = pb::Table { z: 0.1, ..table };
        let set_raised = pb::SceneUpdate { scene_id: "mm".into(), ops: vec![op(pb::scene_op::Op::SetTable(raised))] };
        let status = s.update_scene(&set_raised).status.unwrap();
        assert_eq!(status.code, pb::Code::InvalidArgument as i32);
        assert!(status.message.contains("above the table's plane band"), "{}", status.message);
        assert_eq!(s.status().scenes[0].table, Some(table));
    }

    #[test]
    fn the_ops_after_a_delete_start_a_new_scene() {
        let planner = Arc::new(Planner::bundled().unwrap());
        let s = Service::new(planner, ServiceOptions::default(), "t");
        assert_eq!(s.update_scene(&update("a", 100)).scene.unwrap().place_points, 100);
        let op = |op| pb::SceneOp { op: Some(op) };
        let table = pb::Table { min_x: 0.3, min_y: 0.2, max_x: 0.7, max_y: 0.5, z: 0.1 };
        // Reset and recreate in one update: the table only, none of the old points.
        let reset = pb::SceneUpdate {
            scene_id: "a".into(),
            ops: vec![op(pb::scene_op::Op::Delete(true)), op(pb::scene_op::Op::SetTable(table))],
        };
        let before = lock(&s.scenes)["a"].version;
        let info = s.update_scene(&reset).scene.unwrap();
        assert!(!info.deleted);
        // A new version, not the first one again: a plan that built the old
        // scene's SDF meanwhile must not cache it into the new one.
        assert!(lock(&s.scenes)["a"].version > before);
        assert_eq!((info.place_points, info.table), (0, Some(table)));
        assert_eq!(s.status().scenes.len(), 1);
        // A delete last drops it.
        let drop = pb::SceneUpdate {
            scene_id: "a".into(),
            ops: vec![op(pb::scene_op::Op::SetTable(table)), op(pb::scene_op::Op::Delete(true))],
        };
        assert!(s.update_scene(&drop).scene.unwrap().deleted);
        assert!(s.status().scenes.is_empty());
    }

    #[test]
    fn a_cloud_sent_without_a_camera_drops_the_previous_clouds_camera() {
        let planner = Arc::new(Planner::bundled().unwrap());
        let s = Service::new(planner, ServiceOptions::default(), "t");
        let points: Vec<Point3<f64>> = (0..10).map(|i| Point3::new(0.5, 0.3, 0.01 * i as f64)).collect();
        let eye = Point3::new(-0.5, 0.0, 0.6);
        let set = |camera: Option<Point3<f64>>| pb::SceneUpdate {
            scene_id: "c".into(),
            ops: [pb::CloudRole::Place, pb::CloudRole::Grasp]
                .map(|role| set_cloud(role, api::cloud_message(&points, camera)))
                .into(),
        };
        let cameras = || {
            let scenes = lock(&s.scenes);
            let c = &scenes["c"];
            (c.camera, c.grasp_camera)
        };
        assert_eq!(s.update_scene(&set(Some(eye))).status.unwrap().code, 0);
        assert_eq!(cameras(), (Some(eye), Some(eye)));
        // The camera belongs to the cloud it came with.
        assert_eq!(s.update_scene(&set(None)).status.unwrap().code, 0);
        assert_eq!(cameras(), (None, None));
    }

    /// What a camera at `eye` (−x, above) sees of an L lying along x: the
    /// base's top and front face, the riser's front face and top.
    fn seen_l() -> Vec<Point3<f64>> {
        let steps = |a: f64, b: f64| {
            let n = ((b - a) / 0.005).round() as usize;
            (0..=n).map(move |i| a + (b - a) * i as f64 / n as f64)
        };
        let mut out = vec![];
        for y in steps(-0.03, 0.03) {
            out.extend(steps(-0.1, 0.07).map(|x| Point3::new(x, y, 0.03)));
            out.extend(steps(0.0, 0.03).map(|z| Point3::new(-0.1, y, z)));
            out.extend(steps(0.03, 0.15).map(|z| Point3::new(0.07, y, z)));
            out.extend(steps(0.07, 0.1).map(|x| Point3::new(x, y, 0.15)));
        }
        out
    }

    #[test]
    fn the_object_clouds_camera_origin_carves_the_mirrored_back() {
        let planner = Arc::new(Planner::bundled().unwrap());
        let s = Service::new(planner, ServiceOptions::default(), "t");
        let eye = Point3::new(-0.5, 0.0, 0.6);
        let place: Vec<Point3<f64>> = (0..20).map(|i| Point3::new(0.5 + 0.005 * i as f64, 0.3, 0.05)).collect();
        let table = pb::Table { min_x: 0.2, min_y: 0.1, max_x: 0.8, max_y: 0.6, z: 0.0 };
        // The pick table around the L, seen by the same camera: behind the
        // L's edges the camera sees the table, not nothing.
        let grasp: Vec<Point3<f64>> = (0..=120)
            .flat_map(|i| (0..=60).map(move |j| Point3::new(-0.3 + 0.005 * i as f64, -0.15 + 0.005 * j as f64, 0.0)))
            .collect();
        let request = |scene, camera| pb::PlanRequest {
            scene: Some(scene),
            object: Some(api::cloud_message(&seen_l(), camera)),
            ..Default::default()
        };
        let inline = || {
            pb::plan_request::Scene::InlineScene(pb::InlineScene {
                place: Some(api::cloud_message(&place, None)),
                grasp: Some(api::cloud_message(&grasp, None)),
                table: Some(table),
            })
        };
        let opts = PlannerOptions::default();
        // Points of the phantom riser: the mirror of the real one (x ≈ 0.085) at x ≈ −0.085.
        let phantom = |m: &SceneModel| m.object.points.iter().filter(|p| p.x < -0.065 && p.z > 0.05).count();
        let (mirrored, _) = s.request_model(&request(inline(), None), &opts).unwrap();
        let (carved, cached) = s.request_model(&request(inline(), Some(eye)), &opts).unwrap();
        assert!(!cached);
        assert!(phantom(&mirrored) > 0);
        assert_eq!(phantom(&carved), 0);
        // The same model as the core builds with the camera given directly.
        let object = api::cloud_points(&api::cloud_message(&seen_l(), None), "object").unwrap();
        let direct = Scene {
            object,
            place: api::cloud_points(&api::cloud_message(&place, None), "place").unwrap(),
            grasp: Some(api::cloud_points(&api::cloud_message(&grasp, None), "grasp").unwrap()),
            table: api::table_from(&table).unwrap(),
            camera: None,
            place_labels: None,
            grasp_camera: None,
            object_camera: Some(eye),
        };
        assert_eq!(carved.object.points, SceneModel::build(&direct, &opts.scene).unwrap().object.points);

        // A stored scene: the fresh build and the cached model's new pick side both carve.
        let op = |op| pb::SceneOp { op: Some(op) };
        let set = pb::SceneUpdate {
            scene_id: "l".into(),
            ops: vec![
                op(pb::scene_op::Op::SetTable(table)),
                set_cloud(pb::CloudRole::Place, api::cloud_message(&place, None)),
                set_cloud(pb::CloudRole::Grasp, api::cloud_message(&grasp, None)),
            ],
        };
        assert_eq!(s.update_scene(&set).status.unwrap().code, pb::Code::Ok as i32);
        let stored = || pb::plan_request::Scene::SceneId("l".into());
        for expect_cached in [false, true, true] {
            let (m, cached) = s.request_model(&request(stored(), Some(eye)), &opts).unwrap();
            assert_eq!(cached, expect_cached);
            assert_eq!(m.object.points, carved.object.points);
        }
        let (m, cached) = s.request_model(&request(stored(), None), &opts).unwrap();
        assert!(cached);
        assert_eq!(m.object.points, mirrored.object.points);
    }

    /// The place cloud's labels reach the model from an inline and from a
    /// stored scene (placed objects under labels of their own): with the
    /// shadow fill on, a tall box's shadow up to a low box behind it is
    /// filled without labels and not with them; a wrong count is an error.
    #[test]
    fn the_place_clouds_labels_keep_the_shadow_fill_to_each_object() {
        let planner = Arc::new(Planner::bundled().unwrap());
        let s = Service::new(planner, ServiceOptions::default(), "t");
        let eye = Point3::new(-0.5, 0.0, 0.6);
        // Points on the parallelogram `a` + [0, 1]·`u` + [0, 1]·`v`, n + 1 a side.
        let grid = |a: [f64; 3], u: [f64; 3], v: [f64; 3], n: usize| {
            let (a, u, v) = (Point3::from(a), Vector3::from(u), Vector3::from(v));
            (0..=n).flat_map(move |i| (0..=n).map(move |j| a + (u * i as f64 + v * j as f64) / n as f64))
        };
        // A tall box's front and top (label 1), a low box's top behind its
        // shadow (label 2), the table the camera sees around them (0).
        let mut place: Vec<(Point3<f64>, u32)> = vec![];
        place.extend(grid([-0.15, -0.03, 0.0], [0.0, 0.0, 0.12], [0.0, 0.06, 0.0], 12).map(|p| (p, 1)));
        place.extend(grid([-0.15, -0.03, 0.12], [0.03, 0.0, 0.0], [0.0, 0.06, 0.0], 6).map(|p| (p, 1)));
        place.extend(grid([-0.055, -0.03, 0.04], [0.055, 0.0, 0.0], [0.0, 0.06, 0.0], 6).map(|p| (p, 2)));
        place.extend(
            grid([-0.3, -0.2, 0.0], [0.6, 0.0, 0.0], [0.0, 0.4, 0.0], 60)
                .filter(|p| p.y.abs() > 0.035 || p.x < -0.155 || p.x > 0.005)
                .map(|p| (p, 0)),
        );
        let (points, labels): (Vec<Point3<f64>>, Vec<u32>) = place.into_iter().unzip();
        let table = pb::Table { min_x: -0.3, min_y: -0.2, max_x: 0.3, max_y: 0.2, z: 0.0 };
        let mut opts = PlannerOptions::default();
        opts.scene.fill_place_shadow = true;
        let request = |scene| pb::PlanRequest {
            scene: Some(scene),
            object: Some(api::cloud_message(&seen_l(), None)),
            ..Default::default()
        };
        let inline = |cloud: pb::PointCloud| {
            request(pb::plan_request::Scene::InlineScene(pb::InlineScene {
                place: Some(cloud),
                grasp: None,
                table: Some(table),
            }))
        };
        let labelled = api::labelled_cloud_message(&points, Some(eye), &labels).unwrap();
        let (one, _) = s.request_model(&inline(api::cloud_message(&points, Some(eye))), &opts).unwrap();
        assert!(one.clutter.len() > one.seen_clutter, "{} {}", one.clutter.len(), one.seen_clutter);
        let (apart, _) = s.request_model(&inline(labelled.clone()), &opts).unwrap();
        assert_eq!(apart.clutter.len(), apart.seen_clutter);
        let mut short = labelled.clone();
        short.labels.truncate(8);
        let e = s.request_model(&inline(short), &opts).unwrap_err();
        assert_eq!(e.code, pb::Code::InvalidArgument);
        assert!(e.message.contains("bytes of labels"), "{}", e.message);

        // Stored, with an object placed before the first plan: the placed
        // points join the model as they join one built before them (the
        // support fill, not the camera's), so the order of the first plan
        // and the placement does not change the model.
        let op = |op| pb::SceneOp { op: Some(op) };
        let placed: Vec<Point3<f64>> = grid([0.15, 0.1, 0.05], [0.05, 0.0, 0.0], [0.0, 0.05, 0.0], 10).collect();
        let set = pb::SceneUpdate {
            scene_id: "p".into(),
            ops: vec![
                op(pb::scene_op::Op::SetTable(table)),
                set_cloud(pb::CloudRole::Place, labelled),
                op(pb::scene_op::Op::Placed(pb::Placed {
                    object: Some(api::cloud_message(&placed, None)),
                    place_transform: None,
                })),
            ],
        };
        assert_eq!(s.update_scene(&set).status.unwrap().code, pb::Code::Ok as i32);
        let (m, cached) = s.request_model(&request(pb::plan_request::Scene::SceneId("p".into())), &opts).unwrap();
        assert!(!cached);
        assert_eq!(m.seen_clutter, apart.seen_clutter);
        assert_eq!(m.clutter.len(), m.seen_clutter + placed.len());
        // The other order: a first plan, then the placement.
        let mut later = set.clone();
        later.scene_id = "q".into();
        let placement = later.ops.pop().unwrap();
        assert_eq!(s.update_scene(&later).status.unwrap().code, pb::Code::Ok as i32);
        let q = || request(pb::plan_request::Scene::SceneId("q".into()));
        assert!(!s.request_model(&q(), &opts).unwrap().1);
        let placement = pb::SceneUpdate { scene_id: "q".into(), ops: vec![placement] };
        assert_eq!(s.update_scene(&placement).status.unwrap().code, pb::Code::Ok as i32);
        let (after, cached) = s.request_model(&q(), &opts).unwrap();
        assert!(cached);
        assert_eq!((after.seen_clutter, after.clutter.len()), (m.seen_clutter, m.clutter.len()));
        let sdf = |m: &SceneModel| m.place_sdf.as_ref().unwrap().distances().to_vec();
        assert_eq!(sdf(&after), sdf(&m));
        // The placement, before any plan, added to a model that is then
        // rebuilt (a new table drops it): the same model again.
        let table_again = pb::SceneUpdate { scene_id: "q".into(), ops: vec![op(pb::scene_op::Op::SetTable(table))] };
        assert_eq!(s.update_scene(&table_again).status.unwrap().code, pb::Code::Ok as i32);
        let (rebuilt, cached) = s.request_model(&q(), &opts).unwrap();
        assert!(!cached);
        assert_eq!(sdf(&rebuilt), sdf(&m));
    }
}
