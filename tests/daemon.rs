//! The planning daemon end to end on loopback Zenoh: plans over the
//! protobuf API from a persistent scene, bad input answered with errors,
//! a bounded queue, two daemons sharing one namespace, and the MCAP log
//! read back with the `mcap` crate and replayed.
//!
//! Every session listens or connects on 127.0.0.1 only, multicast scouting
//! off.
#![allow(clippy::unwrap_used, missing_docs)]

use std::net::TcpListener;
use std::path::Path;
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use jpp_core::planner::Planner;
use jpp_server::api::{self, pb};
use jpp_server::daemon::client::Client;
use jpp_server::daemon::config::{Config, ZenohConfig, zenoh_config};
use jpp_server::daemon::log::topic;
use jpp_server::daemon::server::Daemon;
use nalgebra::Point3;
use prost::Message;

fn planner() -> Arc<Planner> {
    static P: OnceLock<Arc<Planner>> = OnceLock::new();
    P.get_or_init(|| Arc::new(Planner::bundled().unwrap())).clone()
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// A daemon on a free loopback port, namespace `ns`, and that port. The
/// port is free when asked for but may be taken before the daemon binds it
/// (tests run in parallel processes), so a bind that fails so is retried
/// on a new port.
fn daemon(ns: &str, log: Option<&Path>, workers: usize, queue: usize) -> (Daemon, u16) {
    let mut cfg = Config { namespace: ns.into(), workers, queue, ..Config::default() };
    cfg.log.dir = log.map(Path::to_path_buf).unwrap_or_default();
    daemon_with(cfg)
}

/// A daemon of `cfg` on a free loopback port (as [`daemon`]).
fn daemon_with(mut cfg: Config) -> (Daemon, u16) {
    for _ in 0..4 {
        let port = free_port();
        cfg.zenoh.listen = vec![endpoint(port)];
        match Daemon::start(&cfg, planner()) {
            Ok(d) => return (d, port),
            Err(e) if e.to_string().contains("Address already in use") => continue,
            Err(e) => panic!("daemon start: {e:#}"),
        }
    }
    panic!("no free loopback port after 4 tries")
}

/// A client peer that listens nowhere and connects to `ports`.
fn client(ns: &str, ports: &[u16]) -> Client {
    let z = ZenohConfig {
        mode: "peer".into(),
        listen: vec![],
        connect: ports.iter().map(|p| endpoint(*p)).collect(),
        multicast_scouting: false,
        config_file: None,
    };
    let c = Client::open(zenoh_config(&z).unwrap(), ns).unwrap();
    // Let the sessions exchange their declarations.
    for _ in 0..100 {
        if c.statuses().map(|s| s.len()).unwrap_or(0) >= ports.len() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    c
}

fn demo_cloud(name: &str) -> Vec<Point3<f64>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/scenes/pick_place");
    jpp_server::cloud_io::read_cloud(&root.join(name)).unwrap()
}

fn table() -> pb::Table {
    pb::Table { min_x: 0.25, min_y: 0.1, max_x: 0.75, max_y: 0.6, z: 0.0 }
}

fn target() -> pb::Task {
    pb::Task {
        kind: Some(pb::task::Kind::Target(pb::TargetPose {
            position: Some(pb::Vec3 { x: 0.45, y: 0.30, z: 0.0875 }),
            yaw: 0.0,
            yaw_weight: None,
        })),
    }
}

fn set_cloud(role: pb::CloudRole, points: &[Point3<f64>]) -> pb::SceneOp {
    let cloud = api::cloud_message(points, None);
    pb::SceneOp { op: Some(pb::scene_op::Op::SetCloud(pb::SetCloud { role: role as i32, cloud: Some(cloud) })) }
}

fn bundled_scene(id: &str) -> pb::SceneUpdate {
    pb::SceneUpdate {
        scene_id: id.into(),
        ops: vec![
            pb::SceneOp { op: Some(pb::scene_op::Op::SetTable(table())) },
            set_cloud(pb::CloudRole::Place, &demo_cloud("place.ply")),
            set_cloud(pb::CloudRole::Grasp, &demo_cloud("grasp.ply")),
        ],
    }
}

fn plan_request(id: &str, scene: pb::plan_request::Scene, skip_motion: bool) -> pb::PlanRequest {
    pb::PlanRequest {
        request_id: id.into(),
        scene: Some(scene),
        object: Some(api::cloud_message(&demo_cloud("object.ply"), None)),
        task: Some(target()),
        planner: pb::PlannerKind::Joint as i32,
        skip_motion,
        ..Default::default()
    }
}

fn inline_scene() -> pb::plan_request::Scene {
    pb::plan_request::Scene::InlineScene(pb::InlineScene {
        place: Some(api::cloud_message(&demo_cloud("place.ply"), None)),
        grasp: Some(api::cloud_message(&demo_cloud("grasp.ply"), None)),
        table: Some(table()),
    })
}

fn code(s: &Option<pb::RpcStatus>) -> pb::Code {
    pb::Code::try_from(s.as_ref().unwrap().code).unwrap()
}

#[test]
fn a_client_plans_in_a_persistent_scene_and_the_log_has_everything() {
    let dir = tempfile::tempdir().unwrap();
    let (d, port) = daemon("persist", Some(dir.path()), 1, 4);
    let c = client("persist", &[port]);

    let r = c.update_scene(&bundled_scene("table1")).unwrap();
    assert_eq!(code(&r.status), pb::Code::Ok, "{:?}", r.status);
    let info = r.scene.unwrap();
    assert_eq!(info.place_points as usize, demo_cloud("place.ply").len());
    assert!(!info.sdf_built);

    // First plan builds the place SDF; it is cached afterwards.
    let first = c.plan(&plan_request("first", pb::plan_request::Scene::SceneId("table1".into()), false)).unwrap();
    assert_eq!(code(&first.status), pb::Code::Ok, "{:?}", first.status);
    assert_eq!(first.request_id, "first");
    assert_eq!(first.daemon_id, d.id());
    let plan = first.plan.clone().unwrap();
    assert_eq!(plan.status, pb::PlanStatus::Success as i32, "{}", plan.reason);
    assert_eq!(plan.q_grasp.len(), 7);
    assert!(plan.trajectory.iter().all(|s| s.positions.len() == s.dof as usize * s.times.len()));
    assert!(!first.diagnostics.unwrap().scene_cached);
    let status = c.status().unwrap();
    assert!(status.scenes.iter().any(|s| s.scene_id == "table1" && s.sdf_built));

    // The executed placement goes into the cached SDF; the next plan reuses it
    // and keeps clear of the object just placed.
    let placed = pb::SceneUpdate {
        scene_id: "table1".into(),
        ops: vec![pb::SceneOp {
            op: Some(pb::scene_op::Op::Placed(pb::Placed {
                object: Some(api::cloud_message(&demo_cloud("object.ply"), None)),
                place_transform: plan.place_transform,
            })),
        }],
    };
    let r = c.update_scene(&placed).unwrap();
    assert_eq!(code(&r.status), pb::Code::Ok);
    assert_eq!(r.scene.as_ref().unwrap().placed_objects, 1);
    assert!(r.scene.unwrap().sdf_built, "a placement must update the SDF, not drop it");
    let second = c.plan(&plan_request("second", pb::plan_request::Scene::SceneId("table1".into()), true)).unwrap();
    assert_eq!(code(&second.status), pb::Code::Ok);
    assert!(second.diagnostics.unwrap().scene_cached);
    let p2 = second.plan.clone().unwrap();
    let x1 = api::pose_from(plan.place_transform.as_ref(), "").unwrap();
    let x2 = api::pose_from(p2.place_transform.as_ref(), "").unwrap();
    if p2.status == pb::PlanStatus::Success as i32 {
        let moved = (x1.translation.vector - x2.translation.vector).norm();
        assert!(moved > 0.02, "the second placement overlaps the first ({moved:.3} m apart)");
    }

    // A cloud streamed on the scene's key replaces its place cloud.
    let small: Vec<Point3<f64>> = demo_cloud("place.ply").into_iter().step_by(2).collect();
    c.stream_cloud("table2", "place", &api::cloud_message(&small, None)).unwrap();
    let mut seen = false;
    for _ in 0..100 {
        let s = c.status().unwrap();
        if s.scenes.iter().any(|s| s.scene_id == "table2" && s.place_points as usize == small.len()) {
            seen = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(seen, "the streamed cloud did not reach the scene");
    c.close().unwrap();
    let files = d.log_files();
    d.shutdown().unwrap();

    // The log, read back with the mcap crate.
    assert_eq!(files.len(), 1);
    let bytes = std::fs::read(&files[0]).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a finished log has a summary");
    assert!(!summary.chunk_indexes.is_empty());
    let mut topics: std::collections::BTreeMap<String, (String, String, usize)> = Default::default();
    let mut responses = vec![];
    let mut scenes = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "protobuf");
        assert!(!schema.data.is_empty());
        let e = topics.entry(m.channel.topic.clone()).or_insert((
            schema.name.clone(),
            m.channel.message_encoding.clone(),
            0,
        ));
        e.2 += 1;
        match m.channel.topic.as_str() {
            topic::PLAN_RESPONSE => responses.push(pb::PlanResponse::decode(&m.data[..]).unwrap()),
            topic::PLAN_SCENE => {
                let s = foxglove::messages::SceneUpdate::decode(&m.data[..]).unwrap();
                let ids: Vec<&str> = s.entities.iter().map(|e| e.id.as_str()).collect();
                for want in ["object/grasp", "object/place", "robot/grasp", "robot/place", "trajectory"] {
                    assert!(ids.contains(&want), "{want} missing from {ids:?}");
                }
                scenes += 1;
            }
            topic::OBJECT_CLOUD | topic::PLACE_CLOUD => {
                let pc = foxglove::messages::PointCloud::decode(&m.data[..]).unwrap();
                assert_eq!(pc.point_stride, 12);
                assert_eq!(pc.data.len() % 12, 0);
            }
            _ => {}
        }
    }
    let count = |t: &str| topics.get(t).map_or(0, |e| e.2);
    let schema = |t: &str| topics.get(t).map(|e| e.0.clone()).unwrap_or_default();
    assert_eq!(count(topic::PLAN_REQUEST), 2);
    assert_eq!(count(topic::PLAN_RESPONSE), 2);
    assert_eq!(count(topic::SCENE_UPDATE), 3, "two updates and one streamed cloud");
    assert_eq!(count(topic::SCENE_RESPONSE), 3);
    assert_eq!(count(topic::OBJECT_CLOUD), 2);
    assert_eq!(count(topic::PLACE_CLOUD), 2);
    assert_eq!(count(topic::GRASP_CLOUD), 1);
    assert_eq!(scenes, 2);
    assert_eq!(schema(topic::PLAN_REQUEST), "jpp.v1.PlanRequest");
    assert_eq!(schema(topic::PLAN_RESPONSE), "jpp.v1.PlanResponse");
    assert_eq!(schema(topic::PLAN_SCENE), "foxglove.SceneUpdate");
    assert_eq!(schema(topic::OBJECT_CLOUD), "foxglove.PointCloud");
    assert_eq!(responses[0].plan, first.plan, "the logged response is the one the client got");

    // Replaying the log reproduces both plans.
    let r = jpp_server::daemon::replay::replay(&files, planner(), Default::default(), 1e-6).unwrap();
    assert_eq!(r.updates, 3);
    assert_eq!(r.plans.len(), 2);
    assert_eq!(r.mismatches(), 0, "{:?}", r.plans);
}

#[test]
fn bad_requests_are_answered_with_errors_and_the_daemon_keeps_serving() {
    let (d, port) = daemon("bad", None, 1, 4);
    let c = client("bad", &[port]);

    // Not a protobuf at all.
    let raw = c.query(&c.keys().plan, vec![0xff, 0xff, 0xff, 0x0f], false).unwrap();
    let r = pb::PlanResponse::decode(&raw[0][..]).unwrap();
    assert_eq!(code(&r.status), pb::Code::InvalidArgument);
    assert!(r.status.unwrap().message.contains("not a jpp.v1.PlanRequest"));
    let raw = c.query(&c.keys().scene_update, b"garbage".to_vec(), false).unwrap();
    let r = pb::SceneUpdateResponse::decode(&raw[0][..]).unwrap();
    assert_eq!(code(&r.status), pb::Code::InvalidArgument);

    // An unknown scene.
    let r = c.plan(&plan_request("u", pb::plan_request::Scene::SceneId("nowhere".into()), true)).unwrap();
    assert_eq!(code(&r.status), pb::Code::NotFound);
    assert!(r.status.unwrap().message.contains("nowhere"));

    // A NaN in the object cloud.
    let mut req = plan_request("nan", inline_scene(), true);
    let obj = req.object.as_mut().unwrap();
    obj.data[24..28].copy_from_slice(&f32::NAN.to_le_bytes());
    let r = c.plan(&req).unwrap();
    assert_eq!(code(&r.status), pb::Code::InvalidArgument);
    assert!(r.status.unwrap().message.contains("object cloud: point 2 is not finite"));

    // A NaN in a scene update is refused and the scene keeps what it had.
    assert_eq!(code(&c.update_scene(&bundled_scene("s")).unwrap().status), pb::Code::Ok);
    let mut bad = demo_cloud("place.ply");
    bad[5].y = f64::NAN;
    let mut upd = pb::SceneUpdate { scene_id: "s".into(), ops: vec![set_cloud(pb::CloudRole::Place, &bad[..10])] };
    upd.ops.insert(0, pb::SceneOp { op: Some(pb::scene_op::Op::SetTable(pb::Table { z: 0.5, ..table() })) });
    let r = c.update_scene(&upd).unwrap();
    assert_eq!(code(&r.status), pb::Code::InvalidArgument);
    assert!(r.status.unwrap().message.starts_with("op 1: place cloud: point 5"));
    let s = c.status().unwrap();
    let kept = s.scenes.iter().find(|s| s.scene_id == "s").unwrap();
    assert_eq!(kept.place_points as usize, demo_cloud("place.ply").len());
    assert_eq!(kept.table.unwrap().z, 0.0, "a failed update must change nothing");

    // A bad table, no task, a wrong start.
    let mut req = plan_request("t", inline_scene(), true);
    req.task = None;
    assert!(c.plan(&req).unwrap().status.unwrap().message.contains("no task"));
    let mut req = plan_request("q", inline_scene(), true);
    req.start = vec![0.0; 3];
    assert_eq!(code(&c.plan(&req).unwrap().status), pb::Code::InvalidArgument);

    // A deadline that passes in the queue, and one that makes no sense.
    let mut req = plan_request("late", inline_scene(), true);
    req.deadline_s = 1e-9;
    let r = c.plan(&req).unwrap();
    assert_eq!(code(&r.status), pb::Code::DeadlineExceeded, "{:?}", r.status);
    req.deadline_s = -1.0;
    assert_eq!(code(&c.plan(&req).unwrap().status), pb::Code::InvalidArgument);
    // Too large for a duration: refused, and the worker lives on. Large
    // but a duration (past what an `Instant` holds): planned, unbounded.
    req.deadline_s = 1e20;
    let r = c.plan(&req).unwrap();
    assert_eq!(code(&r.status), pb::Code::InvalidArgument, "{:?}", r.status);
    assert!(r.status.unwrap().message.contains("too large"));
    req.deadline_s = 1e19;
    let r = c.plan(&req).unwrap();
    assert_eq!(code(&r.status), pb::Code::Ok, "{:?}", r.status);

    // Still serving.
    let r = c.plan(&plan_request("ok", pb::plan_request::Scene::SceneId("s".into()), true)).unwrap();
    assert_eq!(code(&r.status), pb::Code::Ok, "{:?}", r.status);
    assert!(r.plan.is_some());
    let s = c.status().unwrap();
    assert_eq!(
        (s.requests_served, s.requests_rejected),
        (10, 3),
        "10 carried out (or refused by the service), 2 undecodable, 1 past its deadline in the queue"
    );
    // What a client must wait for a plan that sets no deadline.
    assert_eq!(s.default_deadline_s, Config::default().default_deadline_s);
    c.close().unwrap();
    d.shutdown().unwrap();
}

#[test]
fn requests_over_max_request_mb_are_refused_before_they_are_decoded() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = Config { namespace: "big".into(), max_request_mb: 0.02, ..Config::default() };
    cfg.log.dir = dir.path().to_path_buf();
    let (d, port) = daemon_with(cfg);
    let c = client("big", &[port]);
    // The bundled scene's place cloud is well over 20 KiB; a table is not.
    let r = c.update_scene(&bundled_scene("s")).unwrap();
    assert_eq!(code(&r.status), pb::Code::InvalidArgument, "{:?}", r.status);
    assert!(r.status.unwrap().message.contains("over the daemon's max_request_mb"));
    let small = pb::SceneUpdate {
        scene_id: "s".into(),
        ops: vec![pb::SceneOp { op: Some(pb::scene_op::Op::SetTable(table())) }],
    };
    assert_eq!(code(&c.update_scene(&small).unwrap().status), pb::Code::Ok);
    let r = c.plan(&plan_request("inline", inline_scene(), true)).unwrap();
    assert_eq!(code(&r.status), pb::Code::InvalidArgument, "{:?}", r.status);
    assert!(r.status.unwrap().message.contains("plan request"));
    let s = c.status().unwrap();
    assert_eq!((s.requests_served, s.requests_rejected), (1, 2), "the small update served, two refused");
    c.close().unwrap();
    let files = d.log_files();
    d.shutdown().unwrap();
    // Neither refused request was logged: only the small update and the replies.
    let bytes = std::fs::read(files.last().unwrap()).unwrap();
    let topics: Vec<String> =
        mcap::MessageStream::new(&bytes).unwrap().map(|m| m.unwrap().channel.topic.clone()).collect();
    assert_eq!(topics.iter().filter(|t| *t == topic::SCENE_UPDATE).count(), 1, "{topics:?}");
    assert!(!topics.iter().any(|t| t == topic::PLAN_REQUEST), "{topics:?}");
}

#[test]
fn eight_concurrent_requests_with_a_queue_of_four_are_all_answered() {
    let dir = tempfile::tempdir().unwrap();
    let (d, port) = daemon("queue", Some(dir.path()), 1, 4);
    let c = Arc::new(client("queue", &[port]));
    let req = Arc::new(plan_request("", inline_scene(), true));
    let handles: Vec<_> = (0..8)
        .map(|i| {
            let (c, req) = (c.clone(), req.clone());
            std::thread::spawn(move || {
                let mut r = (*req).clone();
                r.request_id = format!("r{i}");
                c.query(&c.keys().plan, r.encode_to_vec(), false).unwrap()
            })
        })
        .collect();
    let mut ok = 0;
    let mut busy = 0;
    let mut ids = vec![];
    for h in handles {
        let replies = h.join().unwrap();
        assert_eq!(replies.len(), 1, "every request gets exactly one reply");
        let r = pb::PlanResponse::decode(&replies[0][..]).unwrap();
        ids.push(r.request_id.clone());
        match code(&r.status) {
            pb::Code::Ok => {
                assert!(r.plan.is_some());
                ok += 1;
            }
            pb::Code::ResourceExhausted => busy += 1,
            other => panic!("unexpected {other:?}: {:?}", r.status),
        }
    }
    ids.sort();
    assert_eq!(ids, (0..8).map(|i| format!("r{i}")).collect::<Vec<_>>());
    // One worker and four places: at most five are taken.
    assert!((1..=5).contains(&ok), "{ok} planned");
    assert_eq!(ok + busy, 8);
    let s = c.status().unwrap();
    assert_eq!(s.requests_rejected, busy as u64);
    drop(c);
    let files = d.log_files();
    d.shutdown().unwrap();
    // The busy ones were refused before they were decoded: the log holds
    // the requests taken, and a response to all eight.
    let mut count = std::collections::BTreeMap::<String, usize>::new();
    for f in files {
        let bytes = std::fs::read(f).unwrap();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            *count.entry(m.unwrap().channel.topic.clone()).or_default() += 1;
        }
    }
    let n = |t: &str| count.get(t).copied().unwrap_or(0);
    assert_eq!((n(topic::PLAN_REQUEST), n(topic::OBJECT_CLOUD), n(topic::PLAN_RESPONSE)), (ok, ok, 8), "{count:?}");
}

#[test]
fn two_daemons_share_a_namespace_and_one_can_stop_mid_run() {
    let (a, pa) = daemon("pair", None, 1, 0);
    let (b, pb_) = daemon("pair", None, 1, 0);
    let ids = [a.id().to_string(), b.id().to_string()];
    let c = Arc::new(client("pair", &[pa, pb_]));
    assert_eq!(c.statuses().unwrap().len(), 2);

    // Scene updates reach both.
    assert_eq!(code(&c.update_scene(&bundled_scene("shared")).unwrap().status), pb::Code::Ok);
    for s in c.statuses().unwrap() {
        assert!(s.scenes.iter().any(|s| s.scene_id == "shared"), "daemon {} lacks the scene", s.daemon_id);
    }

    // Two at once with no queue: one daemon is busy, the client goes to the other.
    let req = plan_request("", pb::plan_request::Scene::SceneId("shared".into()), true);
    let two: Vec<_> = (0..2)
        .map(|i| {
            let (c, mut r) = (c.clone(), req.clone());
            r.request_id = format!("pair{i}");
            std::thread::spawn(move || c.plan(&r).unwrap())
        })
        .collect();
    let answered: Vec<pb::PlanResponse> = two.into_iter().map(|h| h.join().unwrap()).collect();
    for r in &answered {
        assert_eq!(code(&r.status), pb::Code::Ok, "{:?}", r.status);
    }
    assert_ne!(answered[0].daemon_id, answered[1].daemon_id, "both daemons should have planned");

    // A stream of requests; the daemon that answers first is stopped while
    // the next is in flight.
    let (tx, rx) = std::sync::mpsc::channel();
    let c2 = c.clone();
    let stream = std::thread::spawn(move || {
        let mut out = vec![];
        for i in 0..4 {
            let mut r = req.clone();
            r.request_id = format!("s{i}");
            let resp = c2.plan(&r).unwrap();
            tx.send(resp.daemon_id.clone()).unwrap();
            out.push(resp);
        }
        out
    });
    let first = rx.recv().unwrap();
    let (stopped, kept) = if first == ids[0] { (a, b) } else { (b, a) };
    std::thread::sleep(Duration::from_millis(100));
    stopped.shutdown().unwrap();
    let out = stream.join().unwrap();
    for r in &out {
        assert_eq!(code(&r.status), pb::Code::Ok, "{}: {:?}", r.request_id, r.status);
        assert!(r.plan.is_some());
    }
    assert_eq!(out.last().unwrap().daemon_id, kept.id(), "after the stop only the other daemon answers");
    kept.shutdown().unwrap();
}
