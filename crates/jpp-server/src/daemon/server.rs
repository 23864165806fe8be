//! The daemon on Zenoh: queryables for the rpcs, a subscriber for streamed
//! clouds, a bounded queue in front of the planning workers, and a graceful
//! shutdown.
//!
//! Planning is CPU-bound and never runs on Zenoh's threads: a query's
//! callback decodes it, logs it and hands it to the queue (or answers
//! `RESOURCE_EXHAUSTED` at once when the queue is full); worker threads
//! plan and reply. Scene updates and streamed clouds go to one scene thread
//! of their own, so they never wait behind plans.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU32, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Instant;

use anyhow::{Context, Result};
use jpp_core::planner::Planner;
use prost::Message;
use zenoh::Wait;
use zenoh::query::{Query, Queryable};
use zenoh::sample::Sample;

use super::config::Config;
use super::gate::Gate;
use super::log::{McapLog, plan_scene, topic};
use super::service::Service;
use crate::api::{self, ApiError, pb};

/// The key expressions of a namespace.
#[derive(Clone, Debug)]
pub struct Keys {
    /// `jpp/<ns>/plan`: Plan, answered by any one daemon.
    pub plan: String,
    /// `jpp/<ns>/scene/update`: UpdateScene, answered by every daemon.
    pub scene_update: String,
    /// `jpp/<ns>/status`: GetStatus.
    pub status: String,
    /// `jpp/<ns>/scene/*/cloud/*`: streamed clouds (`…/scene/<id>/cloud/place|grasp`).
    pub clouds: String,
    /// `jpp/<ns>/plans`: the response to every request taken up (not to
    /// one refused before planning), published.
    pub plans: String,
    ns: String,
}

impl Keys {
    /// The keys of namespace `ns`.
    pub fn new(ns: &str) -> Self {
        Self {
            plan: format!("jpp/{ns}/plan"),
            scene_update: format!("jpp/{ns}/scene/update"),
            status: format!("jpp/{ns}/status"),
            clouds: format!("jpp/{ns}/scene/*/cloud/*"),
            plans: format!("jpp/{ns}/plans"),
            ns: ns.to_string(),
        }
    }

    /// `jpp/<ns>/daemon/<id>/plan`: Plan, answered by daemon `id` only.
    pub fn daemon_plan(&self, id: &str) -> String {
        format!("jpp/{}/daemon/{id}/plan", self.ns)
    }

    /// The key on which to stream cloud `role` (`place` or `grasp`) of scene `id`.
    pub fn cloud(&self, scene_id: &str, role: &str) -> String {
        format!("jpp/{}/scene/{scene_id}/cloud/{role}", self.ns)
    }
}

enum Job {
    Plan { query: Query, req: Box<pb::PlanRequest>, received: Instant, seq: u32 },
    Update { query: Option<Query>, req: pb::SceneUpdate, seq: u32 },
}

struct Shared {
    service: Service,
    log: Option<McapLog>,
    keys: Keys,
    session: zenoh::Session,
    workers: usize,
    queue: usize,
    /// `max_request_mb` in bytes.
    max_request: usize,
    busy: AtomicUsize,
    /// Plan requests taken and not yet answered (queued + planning).
    taken: AtomicUsize,
    /// Closed when the daemon stops: no job is queued after that.
    gate: Gate,
    seq: AtomicU32,
    started: Instant,
}

impl Shared {
    /// Refuses a payload over `max_request` bytes, before it is copied.
    fn too_large(&self, what: &str, len: usize) -> Option<ApiError> {
        (len > self.max_request).then(|| {
            self.service.count_rejected();
            ApiError::invalid(format!(
                "the {what} is {:.1} MiB, over the daemon's max_request_mb ({:.1}); crop the clouds to the table, \
                 or raise max_request_mb",
                len as f64 / 1048576.0,
                self.max_request as f64 / 1048576.0
            ))
        })
    }

    fn next_seq(&self) -> u32 {
        self.seq.fetch_add(1, Ordering::Relaxed) + 1
    }

    /// Logs, warning on stderr when the log cannot be written (the request
    /// is still answered).
    fn log(&self, f: impl FnOnce(&McapLog) -> Result<()>) {
        if let Some(log) = &self.log
            && let Err(e) = f(log)
        {
            eprintln!("warning: MCAP log: {e:#}");
        }
    }

    fn reply<M: Message>(&self, query: &Query, msg: &M) {
        if let Err(e) = query.reply(query.key_expr().clone(), msg.encode_to_vec()).wait() {
            eprintln!("warning: reply to {}: {e}", query.key_expr());
        }
    }

    fn plan_error(&self, query: &Query, seq: u32, request_id: String, e: &ApiError) {
        let resp = pb::PlanResponse {
            status: Some(e.status()),
            request_id,
            daemon_id: self.service.daemon_id().to_string(),
            ..Default::default()
        };
        self.log(|l| {
            l.proto(topic::PLAN_RESPONSE, seq, &resp)?;
            l.flush()
        });
        self.reply(query, &resp);
    }

    fn status(&self) -> pb::ServiceStatus {
        let mut s = self.service.status();
        s.namespace = self.keys.ns.clone();
        s.workers = self.workers as u32;
        s.busy_workers = self.busy.load(Ordering::Relaxed) as u32;
        s.queued = self.taken.load(Ordering::Relaxed).saturating_sub(self.busy.load(Ordering::Relaxed)) as u32;
        s.queue_capacity = self.queue as u32;
        s.uptime_s = self.started.elapsed().as_secs_f64();
        s.log_path =
            self.log.as_ref().and_then(|l| l.files().last().map(|p| p.display().to_string())).unwrap_or_default();
        s.shutting_down = self.gate.is_closed();
        s
    }

    /// The plan query's callback: admit (or refuse), decode, log, queue. A
    /// request refused for the daemon's state (shutting down, busy) is
    /// refused before it is decoded, and is not logged (its short reply
    /// is); the reply still echoes its `request_id`, read on its own.
    fn on_plan(self: &Arc<Self>, query: Query, tx: &flume::Sender<Job>) {
        let received = Instant::now();
        let seq = self.next_seq();
        if let Some(e) = self.too_large("plan request", query.payload().map_or(0, |p| p.len())) {
            return self.plan_error(&query, seq, String::new(), &e);
        }
        let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
        let unavailable = || ApiError { code: pb::Code::Unavailable, message: "the daemon is shutting down".into() };
        if self.gate.is_closed() {
            self.service.count_rejected();
            return self.plan_error(&query, seq, request_id_of(&bytes), &unavailable());
        }
        // Admission: at most `workers + queue` requests taken at once.
        let capacity = self.workers + self.queue;
        let taken = self.taken.fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| (n < capacity).then_some(n + 1));
        if taken.is_err() {
            self.service.count_rejected();
            let e = ApiError {
                code: pb::Code::ResourceExhausted,
                message: format!("busy: {} workers planning and {} requests queued", self.workers, self.queue),
            };
            return self.plan_error(&query, seq, request_id_of(&bytes), &e);
        }
        // Taken from here on: every way out below gives the place back or
        // hands it to a worker.
        let req = match pb::PlanRequest::decode(bytes.as_slice()) {
            Ok(r) => r,
            Err(e) => {
                self.taken.fetch_sub(1, Ordering::AcqRel);
                self.log(|l| l.malformed(seq, &bytes));
                self.service.count_rejected();
                let e = ApiError::invalid(format!("the payload is not a jpp.v1.PlanRequest: {e}"));
                return self.plan_error(&query, seq, String::new(), &e);
            }
        };
        // Flushed at once: a crash while planning keeps the request that
        // caused it.
        self.log(|l| {
            l.proto(topic::PLAN_REQUEST, seq, &req)?;
            if let Some(o) = &req.object
                && let Ok(points) = api::cloud_points(o, "object")
            {
                l.cloud(topic::OBJECT_CLOUD, seq, &points)?;
            }
            l.flush()
        });
        let id = req.request_id.clone();
        // (The gate closed since the look above: refused as then.)
        let Some(open) = self.gate.enter() else {
            self.taken.fetch_sub(1, Ordering::AcqRel);
            self.service.count_rejected();
            return self.plan_error(&query, seq, id, &unavailable());
        };
        let sent = tx.send(Job::Plan { query, req: Box::new(req), received, seq });
        drop(open);
        if let Err(flume::SendError(Job::Plan { query, .. })) = sent {
            self.taken.fetch_sub(1, Ordering::AcqRel);
            self.plan_error(&query, seq, id, &unavailable());
        }
    }

    fn on_update(self: &Arc<Self>, query: Query, tx: &flume::Sender<Job>) {
        let seq = self.next_seq();
        let len = query.payload().map_or(0, |p| p.len());
        let reply_err = |e: ApiError| {
            let resp = pb::SceneUpdateResponse {
                status: Some(e.status()),
                scene: None,
                daemon_id: self.service.daemon_id().to_string(),
                // Not processed: no number.
                scene_updates: None,
            };
            self.log(|l| l.proto(topic::SCENE_RESPONSE, seq, &resp));
            self.reply(&query, &resp);
        };
        if let Some(e) = self.too_large("scene update", len) {
            return reply_err(e);
        }
        let busy =
            || ApiError { code: pb::Code::ResourceExhausted, message: "busy: too many scene updates queued".into() };
        // (Not decoded when the queue is full now; the send below decides.)
        if tx.is_full() && !self.gate.is_closed() {
            return reply_err(busy());
        }
        let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
        match pb::SceneUpdate::decode(bytes.as_slice()) {
            Err(e) => {
                self.log(|l| l.malformed(seq, &bytes));
                self.service.count_rejected();
                reply_err(ApiError::invalid(format!("the payload is not a jpp.v1.SceneUpdate: {e}")));
            }
            Ok(req) => {
                // A stopping daemon's scene thread has left (or is about to):
                // that is not "busy", and a client need not fail for it.
                let stopping = || ApiError {
                    code: pb::Code::Unavailable,
                    message: "the daemon is shutting down: the update was not applied here".into(),
                };
                let Some(open) = self.gate.enter() else { return reply_err(stopping()) };
                let sent = tx.try_send(Job::Update { query: Some(query.clone()), req, seq });
                drop(open);
                match sent {
                    Ok(()) => {}
                    Err(flume::TrySendError::Full(_)) => reply_err(busy()),
                    Err(flume::TrySendError::Disconnected(_)) => reply_err(stopping()),
                }
            }
        }
    }

    /// A streamed cloud: `…/scene/<id>/cloud/<role>`, applied as a SceneUpdate.
    fn on_cloud(self: &Arc<Self>, sample: Sample, tx: &flume::Sender<Job>) {
        let key = sample.key_expr().as_str().to_string();
        let parts: Vec<&str> = key.split('/').collect();
        let (scene_id, role) = match parts.as_slice() {
            [.., "scene", id, "cloud", role] => (id.to_string(), *role),
            _ => return,
        };
        let role = match role {
            "place" => pb::CloudRole::Place,
            "grasp" => pb::CloudRole::Grasp,
            r => return eprintln!("warning: {key}: unknown cloud role '{r}' (place or grasp)"),
        };
        let seq = self.next_seq();
        if let Some(e) = self.too_large("streamed cloud", sample.payload().len()) {
            return eprintln!("warning: {key}: dropped: {}", e.message);
        }
        let cloud = match pb::PointCloud::decode(sample.payload().to_bytes().as_ref()) {
            Ok(c) => c,
            Err(e) => {
                self.log(|l| l.malformed(seq, &sample.payload().to_bytes()));
                return eprintln!("warning: {key}: not a jpp.v1.PointCloud: {e}");
            }
        };
        let op = pb::SceneOp {
            op: Some(pb::scene_op::Op::SetCloud(pb::SetCloud { role: role as i32, cloud: Some(cloud) })),
        };
        let req = pb::SceneUpdate { scene_id, ops: vec![op] };
        let Some(open) = self.gate.enter() else {
            return eprintln!("warning: {key}: the daemon is shutting down, cloud dropped");
        };
        let sent = tx.try_send(Job::Update { query: None, req, seq });
        drop(open);
        if sent.is_err() {
            eprintln!("warning: {key}: scene updates queue full, cloud dropped");
        }
    }

    fn on_status(&self, query: Query) {
        let s = self.status();
        self.log(|l| l.proto(topic::STATUS, self.next_seq(), &s));
        self.reply(&query, &s);
    }

    /// A worker: plans until the daemon stops. The slot is given back just
    /// before the reply is sent (a client that sends its next request the
    /// moment it has the reply must find the daemon free); logging and
    /// publishing come after.
    fn work(&self, rx: &flume::Receiver<Job>) {
        while let Some(job) = self.gate.next(rx) {
            let Job::Plan { query, req, received, seq } = job else { continue };
            let (resp, planned) = self.plan_job(&req, received);
            self.taken.fetch_sub(1, Ordering::AcqRel);
            self.reply(&query, &resp);
            drop(query);
            self.log(|l| {
                l.proto(topic::PLAN_RESPONSE, seq, &resp)?;
                if let (Some(plan), Some(o)) = (&resp.plan, &req.object)
                    && let Ok(points) = api::cloud_points(o, "object")
                {
                    l.plan_scene(seq, &plan_scene(self.service.planner().robot(), &points, plan))?;
                }
                l.flush()
            });
            if planned && let Err(e) = self.session.put(&self.keys.plans, resp.encode_to_vec()).wait() {
                eprintln!("warning: publishing on {}: {e}", self.keys.plans);
            }
        }
    }

    /// The response to a queued request, and whether it was planned.
    fn plan_job(&self, req: &pb::PlanRequest, received: Instant) -> (pb::PlanResponse, bool) {
        let refuse = |code: pb::Code, message: String| {
            self.service.count_rejected();
            let resp = pb::PlanResponse {
                status: Some(pb::RpcStatus { code: code as i32, message }),
                request_id: req.request_id.clone(),
                daemon_id: self.service.daemon_id().to_string(),
                ..Default::default()
            };
            (resp, false)
        };
        if self.gate.is_closed() {
            return refuse(pb::Code::Unavailable, "cancelled: the daemon is shutting down".into());
        }
        if let Ok(d) = self.service.deadline(req)
            && received.elapsed() > d
        {
            return refuse(
                pb::Code::DeadlineExceeded,
                format!("the deadline of {:.3} s passed in the queue", d.as_secs_f64()),
            );
        }
        self.busy.fetch_add(1, Ordering::Relaxed);
        let resp = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.service.plan(req, received)));
        self.busy.fetch_sub(1, Ordering::Relaxed);
        match resp {
            Ok(r) => (r, true),
            Err(_) => refuse(pb::Code::Internal, "the planner panicked (a bug: please report it with the log)".into()),
        }
    }

    /// The scene thread: applies updates in order.
    fn scenes(&self, rx: &flume::Receiver<Job>) {
        while let Some(job) = self.gate.next(rx) {
            let Job::Update { query, req, seq } = job else { continue };
            self.log(|l| {
                l.proto(topic::SCENE_UPDATE, seq, &req)?;
                for op in &req.ops {
                    if let Some(pb::scene_op::Op::SetCloud(c)) = &op.op
                        && let Some(cloud) = &c.cloud
                        && let Ok(points) = api::cloud_points(cloud, "scene")
                    {
                        let t =
                            if c.role == pb::CloudRole::Grasp as i32 { topic::GRASP_CLOUD } else { topic::PLACE_CLOUD };
                        l.cloud(t, seq, &points)?;
                    }
                }
                l.flush()
            });
            // (A panic, a bug, is answered INTERNAL by the service, and the
            // scene thread serves the next update.)
            let resp = self.service.update_scene(&req);
            if let Some(q) = &query {
                self.reply(q, &resp);
            } else if let Some(s) = &resp.status
                && s.code != pb::Code::Ok as i32
            {
                eprintln!("warning: streamed cloud for scene '{}': {}", req.scene_id, s.message);
            }
            self.log(|l| {
                l.proto(topic::SCENE_RESPONSE, seq, &resp)?;
                l.flush()
            });
        }
    }
}

/// A running daemon. [`Daemon::shutdown`] stops it gracefully; dropping it
/// does the same.
pub struct Daemon {
    shared: Arc<Shared>,
    queryables: Vec<Queryable<()>>,
    subscriber: Option<zenoh::pubsub::Subscriber<()>>,
    threads: Vec<JoinHandle<()>>,
    senders: Option<(flume::Sender<Job>, flume::Sender<Job>)>,
}

impl Daemon {
    /// Opens the Zenoh session of `cfg` and starts serving with `planner`.
    pub fn start(cfg: &Config, planner: Arc<Planner>) -> Result<Self> {
        cfg.validate()?;
        let session = zenoh::open(cfg.zenoh_config()?).wait().map_err(|e| anyhow::anyhow!("opening Zenoh: {e}"))?;
        let daemon_id = session.zid().to_string();
        let opts = cfg.service_options()?;
        let metadata = BTreeMap::from([
            ("daemon_id".to_string(), daemon_id.clone()),
            ("version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
            ("config_toml".to_string(), cfg.to_toml()?),
        ]);
        let log = McapLog::open(&cfg.log, &format!("jpp-{daemon_id}"), metadata)?;
        let keys = Keys::new(&cfg.namespace);
        let shared = Arc::new(Shared {
            service: Service::new(planner, opts, daemon_id.clone()),
            log,
            keys: keys.clone(),
            session: session.clone(),
            workers: cfg.workers,
            queue: cfg.queue,
            max_request: (cfg.max_request_mb * 1024.0 * 1024.0) as usize,
            busy: AtomicUsize::new(0),
            taken: AtomicUsize::new(0),
            gate: Gate::default(),
            seq: AtomicU32::new(0),
            started: Instant::now(),
        });
        // Admission is counted in `taken`, so the channel itself is unbounded.
        let (plan_tx, plan_rx) = flume::unbounded::<Job>();
        let (scene_tx, scene_rx) = flume::bounded::<Job>(64);
        let mut threads = vec![];
        for i in 0..cfg.workers {
            let (sh, rx) = (shared.clone(), plan_rx.clone());
            threads.push(std::thread::Builder::new().name(format!("jpp-worker-{i}")).spawn(move || sh.work(&rx))?);
        }
        let (sh, rx) = (shared.clone(), scene_rx);
        threads.push(std::thread::Builder::new().name("jpp-scenes".into()).spawn(move || sh.scenes(&rx))?);

        let declare = |key: String, f: Box<dyn Fn(Query) + Send + Sync>| -> Result<Queryable<()>> {
            session
                .declare_queryable(&key)
                .complete(true)
                .callback(f)
                .wait()
                .map_err(|e| anyhow::anyhow!("declaring {key}: {e}"))
        };
        let mut queryables = vec![];
        for key in [keys.plan.clone(), keys.daemon_plan(&daemon_id)] {
            let (sh, tx) = (shared.clone(), plan_tx.clone());
            queryables.push(declare(key, Box::new(move |q| sh.on_plan(q, &tx)))?);
        }
        let (sh, tx) = (shared.clone(), scene_tx.clone());
        queryables.push(declare(keys.scene_update.clone(), Box::new(move |q| sh.on_update(q, &tx)))?);
        let sh = shared.clone();
        queryables.push(declare(keys.status.clone(), Box::new(move |q| sh.on_status(q)))?);
        let (sh, tx) = (shared.clone(), scene_tx.clone());
        let subscriber = session
            .declare_subscriber(&keys.clouds)
            .callback(move |s| sh.on_cloud(s, &tx))
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to {}: {e}", keys.clouds))?;
        Ok(Self { shared, queryables, subscriber: Some(subscriber), threads, senders: Some((plan_tx, scene_tx)) })
    }

    /// This daemon's id (its Zenoh session id), as in its replies.
    pub fn id(&self) -> &str {
        self.shared.service.daemon_id()
    }

    /// The key expressions it serves.
    pub fn keys(&self) -> &Keys {
        &self.shared.keys
    }

    /// The MCAP files written so far.
    pub fn log_files(&self) -> Vec<std::path::PathBuf> {
        self.shared.log.as_ref().map(McapLog::files).unwrap_or_default()
    }

    /// Stops serving: new and queued requests are answered `UNAVAILABLE`
    /// (a [`Client`](super::client::Client) then asks another daemon),
    /// running plans finish and are answered, then the queryables are
    /// withdrawn and the log is closed.
    pub fn shutdown(mut self) -> Result<()> {
        self.stop()
    }

    fn stop(&mut self) -> Result<()> {
        let Some(senders) = self.senders.take() else { return Ok(()) };
        // New queries are answered UNAVAILABLE from here on (clients go to
        // another daemon), and the gate waits for a callback that is queueing
        // a job, so the workers see it; the queryables stay declared until the running
        // plans are answered, since Zenoh drops replies to a query whose
        // queryable is gone.
        self.shared.gate.close();
        drop(senders);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        for q in self.queryables.drain(..) {
            q.undeclare().wait().map_err(|e| anyhow::anyhow!("undeclaring a queryable: {e}"))?;
        }
        if let Some(s) = self.subscriber.take() {
            s.undeclare().wait().map_err(|e| anyhow::anyhow!("undeclaring the subscriber: {e}"))?;
        }
        // The session is closed whether or not the log closes cleanly.
        let logged = self.shared.log.as_ref().map_or(Ok(()), |log| log.close().context("closing the MCAP log"));
        self.shared.session.close().wait().map_err(|e| anyhow::anyhow!("closing Zenoh: {e}"))?;
        logged
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Err(e) = self.stop() {
            eprintln!("warning: stopping the daemon: {e:#}");
        }
    }
}

/// `jpp serve`: runs until SIGINT or SIGTERM, then shuts down gracefully.
pub fn serve(cfg: &Config) -> Result<String> {
    let planner = Arc::new(Planner::bundled().context("loading the bundled robot and grasp networks")?);
    let daemon = Daemon::start(cfg, planner)?;
    let (tx, rx) = std::sync::mpsc::channel::<()>();
    let tx = Mutex::new(tx);
    ctrlc::set_handler(move || {
        if let Ok(tx) = tx.lock() {
            let _ = tx.send(());
        }
    })
    .context("installing the SIGINT/SIGTERM handler")?;
    // A Zenoh configuration file replaces the listen and connect keys.
    let endpoints = match &cfg.zenoh.config_file {
        Some(f) => format!("the endpoints of {}", f.display()),
        None => format!("{:?}", cfg.zenoh.listen),
    };
    eprintln!(
        "jpp serve: daemon {} on {endpoints}, namespace '{}' ({}, {}, {}); log {}",
        daemon.id(),
        cfg.namespace,
        daemon.keys().plan,
        daemon.keys().scene_update,
        daemon.keys().status,
        daemon.log_files().last().map_or("off".to_string(), |p| p.display().to_string()),
    );
    let _ = rx.recv();
    eprintln!("jpp serve: shutting down");
    let files = daemon.log_files();
    daemon.shutdown()?;
    Ok(format!(
        "jpp serve: stopped; {} log file(s){}",
        files.len(),
        files.last().map_or(String::new(), |p| format!(", last {}", p.display()))
    ))
}

/// The `request_id` of a `PlanRequest`'s bytes, read without decoding the
/// rest (prost steps over the clouds' bytes); empty if the bytes are not one.
fn request_id_of(bytes: &[u8]) -> String {
    /// `PlanRequest`'s field 1 alone.
    #[derive(Clone, PartialEq, prost::Message)]
    struct RequestId {
        #[prost(string, tag = "1")]
        request_id: String,
    }
    RequestId::decode(bytes).map(|r| r.request_id).unwrap_or_default()
}
