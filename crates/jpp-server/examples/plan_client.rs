//! A client of a running `jpp serve`: sends the bundled scene's clouds as a
//! persistent scene, asks for a plan, reports the executed placement back
//! and prints what the daemon said. Exits with status 1 when the daemon
//! answers with no successful plan (the scene is the bundled one, which
//! plans), so a script can tell.
//!
//! ```text
//! jpp serve &                                   # loopback, tcp/127.0.0.1:7447
//! cargo run -p jpp-server --example plan_client -- [ENDPOINT] [NAMESPACE]
//! ```

use std::path::Path;

use anyhow::{Result, bail};
use jpp_server::api::{self, pb};
use jpp_server::daemon::client::Client;
use jpp_server::daemon::config::{ZenohConfig, zenoh_config};

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let endpoint = args.next().unwrap_or_else(|| "tcp/127.0.0.1:7447".into());
    let ns = args.next().unwrap_or_else(|| "default".into());
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes/pick_place");
    let cloud = |f: &str| -> Result<pb::PointCloud> {
        Ok(api::cloud_message(&jpp_server::cloud_io::read_cloud(&dir.join(f))?, None))
    };
    // A peer that connects to the daemon only: no listening, no multicast.
    let z = ZenohConfig { listen: vec![], connect: vec![endpoint.clone()], ..ZenohConfig::default() };
    let mut client = Client::open(zenoh_config(&z)?, &ns)?;
    // The daemon may still be loading its networks: wait for it a while.
    client.retry_for = std::time::Duration::from_secs(60);
    let status = client.status()?;
    client.retry_for = std::time::Duration::from_secs(5);
    println!(
        "daemon {} (jpp {}), {} worker(s), queue {}",
        status.daemon_id, status.version, status.workers, status.queue_capacity
    );

    let op = |op| pb::SceneOp { op: Some(op) };
    let set = |role: pb::CloudRole, cloud| {
        op(pb::scene_op::Op::SetCloud(pb::SetCloud { role: role as i32, cloud: Some(cloud) }))
    };
    let update = pb::SceneUpdate {
        scene_id: "demo".into(),
        ops: vec![
            op(pb::scene_op::Op::SetTable(pb::Table { min_x: 0.25, min_y: 0.1, max_x: 0.75, max_y: 0.6, z: 0.0 })),
            set(pb::CloudRole::Place, cloud("place.ply")?),
            set(pb::CloudRole::Grasp, cloud("grasp.ply")?),
        ],
    };
    let r = client.update_scene(&update)?;
    let s = r.status.unwrap_or_default();
    if s.code != pb::Code::Ok as i32 {
        bail!("scene update refused: {}", s.message);
    }

    let object = cloud("object.ply")?;
    let request = pb::PlanRequest {
        request_id: "plan_client".into(),
        scene: Some(pb::plan_request::Scene::SceneId("demo".into())),
        object: Some(object.clone()),
        task: Some(api::target_task([0.45, 0.30, 0.0875], 0.0)),
        ..Default::default()
    };
    let r = client.plan(&request)?;
    let s = r.status.unwrap_or_default();
    let Some(plan) = r.plan else { bail!("plan request refused: {}", s.message) };
    let status = pb::PlanStatus::try_from(plan.status).map_or("?", |s| s.as_str_name());
    let t = plan.timings.unwrap_or_default();
    println!(
        "plan {status} in {:.3} s (queue {:.3} s); grasp probability {:.2}, place likelihood {:.2}{}",
        t.total,
        r.diagnostics.unwrap_or_default().queue_seconds,
        plan.grasp_probability,
        plan.place_likelihood,
        if plan.reason.is_empty() { String::new() } else { format!(" ({})", plan.reason) }
    );
    let success = plan.status == pb::PlanStatus::Success as i32;
    if success {
        // As if the robot had executed it: the object now stands at its place.
        let placed = pb::SceneUpdate {
            scene_id: "demo".into(),
            ops: vec![op(pb::scene_op::Op::Placed(pb::Placed {
                object: Some(object),
                place_transform: plan.place_transform,
            }))],
        };
        let info = client.update_scene(&placed)?.scene.unwrap_or_default();
        println!("scene 'demo': {} placed object(s), {} place points", info.placed_objects, info.place_points);
    }
    client.close()?;
    if !success {
        bail!("the daemon found no plan for the bundled scene: {status} {}", plan.reason);
    }
    Ok(())
}
