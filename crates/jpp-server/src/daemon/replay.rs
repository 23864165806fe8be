//! `jpp replay LOG.mcap…`: re-runs the logged scene updates in their
//! logged order and each plan request after the updates it saw (as its
//! response's diagnostics count them), in process, and reports whether the
//! plans match the logged ones.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use jpp_core::planner::Planner;
use prost::Message;

use super::log::topic;
use super::service::{Service, ServiceOptions};
use crate::api::pb;

/// A logged request.
enum Logged {
    Update(pb::SceneUpdate),
    Plan(Box<pb::PlanRequest>),
}

/// How one replayed plan compares with the logged one.
#[derive(Debug, Clone)]
pub struct Comparison {
    /// The request's MCAP sequence.
    pub sequence: u32,
    /// The request's id.
    pub request_id: String,
    /// Whether it matched.
    pub matches: bool,
    /// What differs (empty when it matches).
    pub difference: String,
}

/// The replay of a log.
#[derive(Debug, Default)]
pub struct Replay {
    /// Scene updates applied.
    pub updates: usize,
    /// One per replayed plan request.
    pub plans: Vec<Comparison>,
    /// Requests not replayed: the daemon refused them (busy, shutting down,
    /// deadline passed in the queue) or their response is missing.
    pub skipped: usize,
    /// Files that end early (a daemon that crashed, or is still writing
    /// them): read up to their last whole record, each with what stopped
    /// the reading there.
    pub cut_short: Vec<(PathBuf, String)>,
}

impl Replay {
    /// Plans that did not match.
    pub fn mismatches(&self) -> usize {
        self.plans.iter().filter(|c| !c.matches).count()
    }
}

/// What `files` hold, by sequence.
#[derive(Default)]
struct Read {
    requests: BTreeMap<u32, Logged>,
    responses: BTreeMap<u32, pb::PlanResponse>,
    /// Each processed update's number (`SceneUpdateResponse::scene_updates`).
    numbers: BTreeMap<u32, u64>,
    /// The files cut short (read to their last whole record), and why.
    cut_short: Vec<(PathBuf, String)>,
}

fn reads(files: &[PathBuf]) -> Result<Read> {
    let mut read = Read::default();
    let Read { requests, responses, numbers, cut_short } = &mut read;
    for f in files {
        let bytes = std::fs::read(f).with_context(|| format!("reading {}", f.display()))?;
        for m in mcap::MessageStream::new(&bytes).with_context(|| format!("{}", f.display()))? {
            // A crashed daemon's file ends inside a record, without its
            // summary and footer: everything before that is replayed.
            let m = match m {
                Ok(m) => m,
                Err(e) => {
                    cut_short.push((f.clone(), e.to_string()));
                    break;
                }
            };
            let bad =
                |e: prost::DecodeError| anyhow::anyhow!("{}: {} #{}: {e}", f.display(), m.channel.topic, m.sequence);
            match m.channel.topic.as_str() {
                topic::SCENE_UPDATE => {
                    requests.insert(m.sequence, Logged::Update(pb::SceneUpdate::decode(&m.data[..]).map_err(bad)?));
                }
                topic::PLAN_REQUEST => {
                    let r = pb::PlanRequest::decode(&m.data[..]).map_err(bad)?;
                    requests.insert(m.sequence, Logged::Plan(Box::new(r)));
                }
                topic::PLAN_RESPONSE => {
                    responses.insert(m.sequence, pb::PlanResponse::decode(&m.data[..]).map_err(bad)?);
                }
                topic::SCENE_RESPONSE => {
                    if let Some(n) = pb::SceneUpdateResponse::decode(&m.data[..]).map_err(bad)?.scene_updates {
                        numbers.insert(m.sequence, n);
                    }
                }
                _ => {}
            }
        }
    }
    Ok(read)
}

fn compare(logged: &pb::PlanResponse, now: &pb::PlanResponse, tol: f64) -> String {
    let code = |r: &pb::PlanResponse| r.status.as_ref().map_or(0, |s| s.code);
    if code(logged) != code(now) {
        return format!("reply code {} then, {} now", code(logged), code(now));
    }
    let (Some(a), Some(b)) = (&logged.plan, &now.plan) else { return String::new() };
    if a.status != b.status {
        return format!("plan status {} then, {} now ({})", a.status, b.status, b.reason);
    }
    let max_diff = |x: &[f64], y: &[f64]| {
        if x.len() != y.len() { f64::INFINITY } else { x.iter().zip(y).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max) }
    };
    let d = max_diff(&a.q_grasp, &b.q_grasp).max(max_diff(&a.q_place, &b.q_place)).max((a.preshape - b.preshape).abs());
    if d > tol {
        return format!("joint configurations differ by {d:.3e} rad");
    }
    String::new()
}

/// Replays `files` (one log, possibly rotated into several files, in order).
pub fn replay(files: &[PathBuf], planner: Arc<Planner>, opts: ServiceOptions, tol: f64) -> Result<Replay> {
    if files.is_empty() {
        bail!("no log files given");
    }
    let Read { requests, responses, numbers, cut_short } = reads(files)?;
    let service = Service::new(planner, opts, "replay");
    let mut out = Replay { cut_short, ..Replay::default() };
    // Updates in the order the daemon applied them (their responses number
    // them; one without a number, as in an older log or one the daemon died
    // applying, after those with one, in log order), and each plan after
    // those numbered up to the count it saw (its response's diagnostics; a
    // plan queued behind an update may have run before or after it), or,
    // in a log without that count, after the updates logged before it.
    let mut updates = vec![];
    let mut plans = vec![];
    for (seq, req) in requests {
        match req {
            Logged::Update(u) => updates.push((numbers.get(&seq).copied(), seq, u)),
            Logged::Plan(p) => {
                let Some(logged) = responses.get(&seq) else {
                    out.skipped += 1;
                    continue;
                };
                let code = logged.status.as_ref().map_or(0, |s| s.code);
                let refused = [pb::Code::ResourceExhausted, pb::Code::Unavailable, pb::Code::DeadlineExceeded];
                if refused.iter().any(|c| *c as i32 == code) {
                    out.skipped += 1;
                    continue;
                }
                let diag = logged.diagnostics.as_ref();
                let saw = diag.and_then(|d| d.scene_updates);
                let logged_before = updates.len();
                // The time it waited in the queue comes off its deadline, as it did.
                let waited = diag.map_or(0.0, |d| d.queue_seconds);
                plans.push((saw, logged_before, seq, p, logged, waited));
            }
        }
    }
    updates.sort_by_key(|(number, seq, _)| (number.unwrap_or(u64::MAX), *seq));
    let mut plans: Vec<_> = plans
        .into_iter()
        .map(|(saw, logged_before, seq, p, logged, waited)| {
            let after = match saw {
                Some(n) => updates.iter().take_while(|(number, ..)| number.is_some_and(|m| m <= n)).count(),
                None => logged_before,
            };
            (after, seq, p, logged, waited)
        })
        .collect();
    plans.sort_by_key(|(after, seq, ..)| (*after, *seq));
    let mut applied = 0;
    for (after, seq, p, logged, waited) in plans {
        while applied < after.min(updates.len()) {
            service.update_scene(&updates[applied].2);
            applied += 1;
        }
        let waited = Duration::try_from_secs_f64(waited).unwrap_or_default();
        let received = Instant::now().checked_sub(waited).unwrap_or_else(Instant::now);
        let now = service.plan(&p, received);
        let difference = compare(logged, &now, tol);
        out.plans.push(Comparison {
            sequence: seq,
            request_id: p.request_id.clone(),
            matches: difference.is_empty(),
            difference,
        });
    }
    for (_, _, u) in &updates[applied..] {
        service.update_scene(u);
    }
    out.updates = updates.len();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::config::LogConfig;
    use crate::daemon::log::McapLog;

    const TABLE: pb::Table = pb::Table { min_x: 0.3, min_y: -0.3, max_x: 0.7, max_y: 0.3, z: 0.0 };

    /// A log in `dir`, its files named after `stem`.
    fn log_in(dir: &std::path::Path, stem: &str) -> McapLog {
        let cfg = LogConfig { dir: dir.to_path_buf(), max_file_mb: 256.0, chunk_kb: 64, compression: "zstd".into() };
        McapLog::open(&cfg, stem, BTreeMap::new()).unwrap().unwrap()
    }

    /// A crashed daemon's log (no summary, no footer, the last chunk cut)
    /// replays up to its last whole record, and says that it ends early.
    #[test]
    fn the_log_of_a_crashed_daemon_replays_to_where_it_ends() {
        let dir = tempfile::tempdir().unwrap();
        let log = log_in(dir.path(), "crash");
        let update = |id: &str| pb::SceneUpdate {
            scene_id: id.into(),
            ops: vec![pb::SceneOp { op: Some(pb::scene_op::Op::SetTable(TABLE)) }],
        };
        log.proto(topic::SCENE_UPDATE, 1, &update("a")).unwrap();
        log.flush().unwrap();
        log.proto(topic::SCENE_UPDATE, 2, &update("b")).unwrap();
        log.flush().unwrap();
        // Written, not flushed, when the process dies.
        log.proto(topic::SCENE_UPDATE, 3, &update("c")).unwrap();
        let path = log.files()[0].clone();
        std::mem::forget(log);
        // And the last record cut in the middle, as a crash mid-write leaves it.
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 7]).unwrap();
        let planner = Arc::new(Planner::bundled().unwrap());
        let r = replay(std::slice::from_ref(&path), planner, ServiceOptions::default(), 1e-6).unwrap();
        assert_eq!(r.updates, 2);
        assert_eq!(r.cut_short.len(), 1, "{:?}", r.cut_short);
        assert_eq!(r.cut_short[0].0, path);
    }

    /// A plan queued behind an update that made its scene, and run before
    /// it (so NOT_FOUND): replayed before that update, as its response's
    /// count of updates says, it matches; replayed in the log's order it
    /// would find the scene.
    #[test]
    fn a_plan_is_replayed_after_the_updates_it_saw() {
        let dir = tempfile::tempdir().unwrap();
        let log = log_in(dir.path(), "order");
        let update = pb::SceneUpdate {
            scene_id: "s".into(),
            ops: vec![pb::SceneOp { op: Some(pb::scene_op::Op::SetTable(TABLE)) }],
        };
        let object: Vec<nalgebra::Point3<f64>> =
            (0..20).map(|i| nalgebra::Point3::new(0.5, 0.0, 0.005 * i as f64)).collect();
        let request = pb::PlanRequest {
            request_id: "early".into(),
            scene: Some(pb::plan_request::Scene::SceneId("s".into())),
            object: Some(crate::api::cloud_message(&object, None)),
            task: Some(pb::Task { kind: Some(pb::task::Kind::Pack(pb::Pack {})) }),
            ..Default::default()
        };
        // What a daemon answered: the plan ran before the update.
        let planner = Arc::new(Planner::bundled().unwrap());
        let daemon = Service::new(planner.clone(), ServiceOptions::default(), "daemon");
        let early = daemon.plan(&request, Instant::now());
        assert_eq!(early.status.as_ref().unwrap().code, pb::Code::NotFound as i32);
        assert_eq!(early.diagnostics.as_ref().unwrap().scene_updates, Some(0));
        let applied = daemon.update_scene(&update);
        assert_eq!(applied.scene_updates, Some(1));
        log.proto(topic::SCENE_UPDATE, 1, &update).unwrap();
        log.proto(topic::SCENE_RESPONSE, 1, &applied).unwrap();
        log.proto(topic::PLAN_REQUEST, 2, &request).unwrap();
        log.proto(topic::PLAN_RESPONSE, 2, &early).unwrap();
        log.close().unwrap();
        let r = replay(&log.files(), planner, ServiceOptions::default(), 1e-6).unwrap();
        assert_eq!((r.updates, r.plans.len(), r.mismatches()), (1, 1, 0), "{:?}", r.plans);
    }
}
