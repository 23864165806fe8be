//! A Rust client of the daemon over Zenoh (the Python one is in jpp-py).
//!
//! - [`Client::plan`] asks the daemons of the namespace for their status
//!   and sends the request to the least loaded by its own key
//!   (`jpp/<ns>/daemon/<id>/plan`); if it answers busy or shutting down,
//!   the next; if none answers, it tries again until `retry_for` has
//!   passed. (`jpp/<ns>/plan` reaches any one daemon for clients that
//!   just want an answer.)
//! - [`Client::update_scene`] goes to every daemon, since each holds its
//!   own copy of the scenes.

use std::time::{Duration, Instant};

use prost::Message;
use zenoh::Wait;
use zenoh::query::{ConsolidationMode, QueryTarget};

use super::server::Keys;
use crate::api::pb;

/// Why a request got no usable answer.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// No daemon answered within the timeout.
    #[error("no jpp daemon answered on '{key}' within {timeout:?}: is `jpp serve` running on this Zenoh network?")]
    NoDaemon {
        /// The key queried.
        key: String,
        /// The timeout.
        timeout: Duration,
    },
    /// A reply that is not the expected message.
    #[error("malformed reply on '{key}': {reason}")]
    Malformed {
        /// The key queried.
        key: String,
        /// The decoder's words.
        reason: String,
    },
    /// Zenoh itself failed.
    #[error("zenoh: {0}")]
    Zenoh(String),
}

/// The daemons of `daemons` that hold the stored scene `req` plans in,
/// where any does; else (an inline scene, or no daemon has it) all of them.
fn holding_the_scene(daemons: Vec<pb::ServiceStatus>, req: &pb::PlanRequest) -> Vec<pb::ServiceStatus> {
    let Some(pb::plan_request::Scene::SceneId(id)) = &req.scene else { return daemons };
    let holds = |s: &pb::ServiceStatus| s.scenes.iter().any(|i| &i.scene_id == id);
    if daemons.iter().any(holds) { daemons.into_iter().filter(holds).collect() } else { daemons }
}

/// A client of the daemons of one namespace.
pub struct Client {
    session: zenoh::Session,
    keys: Keys,
    /// How long to wait for a reply.
    pub timeout: Duration,
    /// How long to keep resending when no daemon answers or one is shutting down.
    pub retry_for: Duration,
    /// How long to wait for status replies (they come at once from a
    /// running daemon; a daemon that just left may leave a query waiting).
    pub status_timeout: Duration,
}

impl Client {
    /// A client on a new Zenoh session with `config`, for namespace `ns`.
    pub fn open(config: zenoh::Config, ns: &str) -> Result<Self, ClientError> {
        let session = zenoh::open(config).wait().map_err(|e| ClientError::Zenoh(e.to_string()))?;
        Ok(Self {
            session,
            keys: Keys::new(ns),
            timeout: Duration::from_secs(60),
            retry_for: Duration::from_secs(5),
            status_timeout: Duration::from_secs(2),
        })
    }

    /// The key expressions used.
    pub fn keys(&self) -> &Keys {
        &self.keys
    }

    /// The session (to publish clouds, subscribe to plans, …).
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// Sends `payload` on `key` and returns the replies' payloads.
    pub fn query(&self, key: &str, payload: Vec<u8>, all: bool) -> Result<Vec<Vec<u8>>, ClientError> {
        self.query_for(key, payload, all, self.timeout)
    }

    fn query_for(
        &self,
        key: &str,
        payload: Vec<u8>,
        all: bool,
        timeout: Duration,
    ) -> Result<Vec<Vec<u8>>, ClientError> {
        let (target, consolidation) = if all {
            (QueryTarget::All, ConsolidationMode::None)
        } else {
            (QueryTarget::BestMatching, ConsolidationMode::None)
        };
        let replies = self
            .session
            .get(key)
            .payload(payload)
            .target(target)
            .consolidation(consolidation)
            .timeout(timeout)
            .wait()
            .map_err(|e| ClientError::Zenoh(e.to_string()))?;
        let mut out = vec![];
        let mut error = None;
        while let Ok(reply) = replies.recv() {
            match reply.result() {
                Ok(sample) => out.push(sample.payload().to_bytes().into_owned()),
                // Zenoh's own "Timeout" error reply: no (more) answers.
                Err(e) => error = Some(String::from_utf8_lossy(&e.payload().to_bytes()).into_owned()),
            }
            if !all && !out.is_empty() {
                break;
            }
        }
        match error {
            Some(e) if out.is_empty() && e != "Timeout" => {
                Err(ClientError::Malformed { key: key.into(), reason: format!("error reply: {e}") })
            }
            _ => Ok(out),
        }
    }

    fn decode<M: Message + Default>(key: &str, bytes: &[u8]) -> Result<M, ClientError> {
        M::decode(bytes).map_err(|e| ClientError::Malformed { key: key.into(), reason: e.to_string() })
    }

    /// One reply from `key`, resent while none comes (for `retry_for`).
    fn ask<M: Message + Default>(&self, key: &str, payload: &[u8]) -> Result<M, ClientError> {
        let start = Instant::now();
        loop {
            if let Some(b) = self.query(key, payload.to_vec(), false)?.first() {
                return Self::decode(key, b);
            }
            if start.elapsed() > self.retry_for {
                return Err(ClientError::NoDaemon { key: key.into(), timeout: self.timeout });
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// `Plan`: to the least loaded daemon that answers the status query,
    /// then the next ones while they answer busy or shutting down; if none
    /// answers, again until `retry_for` has passed. A plan in a stored
    /// scene goes only to the daemons that hold it, where any does (one
    /// started after the scene was sent holds none). Each daemon gets
    /// `timeout`, or the plan's deadline and 5 s if longer (`plan_wait`).
    pub fn plan(&self, req: &pb::PlanRequest) -> Result<pb::PlanResponse, ClientError> {
        let code = |r: &pb::PlanResponse| r.status.as_ref().map_or(pb::Code::Ok as i32, |s| s.code);
        let payload = req.encode_to_vec();
        let start = Instant::now();
        loop {
            let mut daemons: Vec<pb::ServiceStatus> =
                self.statuses()?.into_iter().filter(|s| !s.shutting_down).collect();
            daemons = holding_the_scene(daemons, req);
            daemons.sort_by_key(|s| (s.queued + s.busy_workers, s.daemon_id.clone()));
            let mut busy = None;
            for s in daemons {
                let key = self.keys.daemon_plan(&s.daemon_id);
                let wait = plan_wait(self.timeout, req.deadline_s, s.default_deadline_s);
                let Some(b) = self.query_for(&key, payload.clone(), false, wait)?.into_iter().next() else { continue };
                let r: pb::PlanResponse = Self::decode(&key, &b)?;
                match code(&r) {
                    c if c == pb::Code::ResourceExhausted as i32 => busy = Some(r),
                    c if c == pb::Code::Unavailable as i32 => {}
                    _ => return Ok(r),
                }
            }
            // Busy is an answer; a daemon shutting down is not.
            if let Some(r) = busy {
                return Ok(r);
            }
            if start.elapsed() > self.retry_for {
                return Err(ClientError::NoDaemon { key: self.keys.plan.clone(), timeout: self.timeout });
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// `UpdateScene` on every daemon; the first reply that is not OK, else
    /// the first reply (a daemon shutting down, UNAVAILABLE, is passed over
    /// where another one answered). Not atomic across daemons: where one
    /// refuses an update that another applied, the reply is the refusal,
    /// and the daemons' scenes differ until the scene is sent again (a
    /// `placed` op sent twice is two placements).
    pub fn update_scene(&self, req: &pb::SceneUpdate) -> Result<pb::SceneUpdateResponse, ClientError> {
        let key = &self.keys.scene_update;
        // Every daemon answers at once; a short wait bounds the cost of one
        // that just left.
        let replies = self.query_for(key, req.encode_to_vec(), true, 5 * self.status_timeout)?;
        let mut decoded: Vec<pb::SceneUpdateResponse> =
            replies.iter().map(|b| Self::decode(key, b)).collect::<Result<_, _>>()?;
        if decoded.is_empty() {
            return Err(ClientError::NoDaemon { key: key.clone(), timeout: self.timeout });
        }
        Ok(decoded.swap_remove(update_reply(&decoded, req.ops.is_empty())))
    }

    /// `GetStatus` of one daemon.
    pub fn status(&self) -> Result<pb::ServiceStatus, ClientError> {
        self.ask(&self.keys.status, &pb::StatusRequest {}.encode_to_vec())
    }

    /// `GetStatus` of every daemon that answers.
    pub fn statuses(&self) -> Result<Vec<pb::ServiceStatus>, ClientError> {
        let key = &self.keys.status;
        let replies = self.query_for(key, pb::StatusRequest {}.encode_to_vec(), true, self.status_timeout)?;
        replies.iter().map(|b| Self::decode(key, b)).collect()
    }

    /// Publishes a cloud for scene `scene_id` (`role`: place or grasp).
    pub fn stream_cloud(&self, scene_id: &str, role: &str, cloud: &pb::PointCloud) -> Result<(), ClientError> {
        self.session
            .put(self.keys.cloud(scene_id, role), cloud.encode_to_vec())
            .wait()
            .map_err(|e| ClientError::Zenoh(e.to_string()))
    }

    /// Closes the session.
    pub fn close(self) -> Result<(), ClientError> {
        self.session.close().wait().map_err(|e| ClientError::Zenoh(e.to_string()))
    }
}

/// How long to wait for one daemon's answer to a plan before taking its
/// silence for absence: `timeout`, or the plan's deadline and a 5 s margin
/// if that is longer. The plan's deadline is the request's, or for one
/// that sets none (0), the daemon's default (`ServiceStatus`). A deadline
/// the daemon refuses at once (negative, not finite) waits `timeout`.
fn plan_wait(timeout: Duration, deadline_s: f64, default_s: f64) -> Duration {
    let d = if deadline_s == 0.0 { default_s } else { deadline_s };
    // (Zenoh takes no timeout past what its clock holds: at most 1e9 s.)
    let deadline = match d {
        d if d.is_finite() && d >= 0.0 => Duration::try_from_secs_f64(d.min(1e9) + 5.0).unwrap_or_default(),
        _ => Duration::ZERO,
    };
    timeout.max(deadline)
}

/// Which of the daemons' answers to a scene update the caller gets: the
/// first error, else the first answer; for an update without ops (`reading`
/// a scene's info), the first answer that found the scene, if one did (a
/// daemon started after the scene was sent holds none). A daemon that is
/// shutting down (UNAVAILABLE) is passed over where another one answered:
/// the update is the others' to apply.
fn update_reply(replies: &[pb::SceneUpdateResponse], reading: bool) -> usize {
    let code = |r: &pb::SceneUpdateResponse| r.status.as_ref().map_or(pb::Code::Ok as i32, |s| s.code);
    let leaving = |r: &pb::SceneUpdateResponse| code(r) == pb::Code::Unavailable as i32;
    let first_ok = replies.iter().position(|r| code(r) == pb::Code::Ok as i32).filter(|_| reading);
    let first_error = replies.iter().position(|r| code(r) != pb::Code::Ok as i32 && !leaving(r));
    let first_staying = replies.iter().position(|r| !leaving(r));
    first_ok.or(first_error).or(first_staying).unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn answer(code: pb::Code) -> pb::SceneUpdateResponse {
        pb::SceneUpdateResponse {
            status: Some(pb::RpcStatus { code: code as i32, message: String::new() }),
            ..Default::default()
        }
    }

    #[test]
    fn a_plan_in_a_stored_scene_goes_to_the_daemons_that_hold_it() {
        let daemon = |id: &str, scenes: &[&str]| pb::ServiceStatus {
            daemon_id: id.into(),
            scenes: scenes.iter().map(|s| pb::SceneInfo { scene_id: s.to_string(), ..Default::default() }).collect(),
            ..Default::default()
        };
        let all = vec![daemon("new", &[]), daemon("a", &["s"]), daemon("b", &["s", "t"])];
        let ids = |d: Vec<pb::ServiceStatus>| d.into_iter().map(|s| s.daemon_id).collect::<Vec<_>>();
        let in_scene = |id: &str| pb::PlanRequest {
            scene: Some(pb::plan_request::Scene::SceneId(id.into())),
            ..Default::default()
        };
        assert_eq!(ids(holding_the_scene(all.clone(), &in_scene("s"))), ["a", "b"]);
        assert_eq!(ids(holding_the_scene(all.clone(), &in_scene("t"))), ["b"]);
        // Held by none: every daemon (each answers NOT_FOUND, as it should).
        assert_eq!(ids(holding_the_scene(all.clone(), &in_scene("u"))), ["new", "a", "b"]);
        let inline = pb::PlanRequest {
            scene: Some(pb::plan_request::Scene::InlineScene(pb::InlineScene::default())),
            ..Default::default()
        };
        assert_eq!(ids(holding_the_scene(all, &inline)), ["new", "a", "b"]);
    }

    #[test]
    fn a_plan_is_waited_for_until_its_deadline_or_the_daemons_default() {
        let s = Duration::from_secs_f64;
        let t = s(60.0);
        assert_eq!(plan_wait(t, 0.0, 30.0), t, "the daemon's 30 s default is within the timeout");
        assert_eq!(plan_wait(t, 0.0, 120.0), s(125.0), "a daemon configured to plan longer is waited for");
        assert_eq!(plan_wait(t, 90.0, 30.0), s(95.0), "the request's own deadline wins");
        assert_eq!(plan_wait(t, 0.0, 0.0), t, "a daemon that does not say");
        for refused in [-1.0, f64::NAN, f64::INFINITY] {
            assert_eq!(plan_wait(t, refused, 30.0), t, "{refused}");
        }
        assert_eq!(plan_wait(t, 1e20, 30.0), s(1e9 + 5.0), "capped where Zenoh's clock ends");
    }

    #[test]
    fn a_daemon_shutting_down_does_not_fail_a_scene_update_the_others_applied() {
        use pb::Code::{InvalidArgument, NotFound, Ok, Unavailable};
        let replies = |codes: &[pb::Code]| codes.iter().map(|c| answer(*c)).collect::<Vec<_>>();
        let pick = |codes: &[pb::Code]| update_reply(&replies(codes), false);
        assert_eq!(pick(&[Unavailable, Ok]), 1);
        assert_eq!(pick(&[Ok, Unavailable, InvalidArgument]), 2);
        assert_eq!(pick(&[Ok, Ok]), 0);
        // Only daemons that are leaving: that is the answer.
        assert_eq!(pick(&[Unavailable, Unavailable]), 0);
        // Reading a scene's info (no ops): a daemon that holds it answers,
        // though another (started later) has none.
        let read = |codes: &[pb::Code]| update_reply(&replies(codes), true);
        assert_eq!(read(&[NotFound, Ok]), 1);
        assert_eq!(read(&[NotFound, Unavailable]), 0);
        assert_eq!(pick(&[NotFound, Ok]), 0);
    }
}
