//! Writes `assets/scenes/pick_place/{scene,plan}.json`: a sugar box on the
//! pick table, three clutter objects on the place table, and a hand-made
//! top-grasp plan that jpp-sim's own demo executes; and the clouds the
//! planner sees of it, with `planning.json` (table and task), for `jpp demo`.
//! `cargo run -p jpp-sim --example make_pick_place_asset`
#![allow(clippy::unwrap_used)]

use std::path::Path;

use jpp_sim::exec::{ExecPlan, Waypoint};
use jpp_sim::grasps::{HandReach, top_grasp};
use jpp_sim::hand::HandModel;
use jpp_sim::object::ycb_like;
use jpp_sim::pose::Pose;
use jpp_sim::scene::{Scene, SceneObject, default_tables};
use nalgebra::{Isometry3, Vector3};

fn main() {
    let lib = ycb_like();
    let obj = |id: &str, table: &str, name: &str, x: f64, y: f64, yaw: f64| SceneObject {
        id: id.into(),
        table: table.into(),
        object: lib.iter().find(|o| o.name == name).unwrap().clone(),
        pose: Pose::from_iso(&Isometry3::new(Vector3::new(x, y, 0.0), Vector3::z() * yaw)),
    };
    let scene = Scene {
        robot_base: Pose::default(),
        tables: default_tables(),
        objects: vec![
            obj("target", "pick", "sugar_box", 0.5, -0.4, 0.0),
            obj("bottle", "place", "mustard_bottle", 0.62, 0.48, 0.4),
            obj("can", "place", "soup_can", 0.36, 0.47, 0.0),
            obj("cube", "place", "rubiks_cube", 0.64, 0.2, 0.3),
        ],
        target: Some("target".into()),
    };
    let reach = HandReach::of(&HandModel::bundled().unwrap());
    let top = 0.175;
    let grasp = top_grasp(&reach, [0.5, -0.4], top, 0.0, 0.08, 0.0);
    let place = top_grasp(&reach, [0.45, 0.30], top + 0.01, 0.0, 0.08, 0.0);
    let plan = ExecPlan {
        object: "target".into(),
        preshape: 0.0,
        grasp: Waypoint::Palm { palm: grasp.palm },
        place: Waypoint::Palm { palm: place.palm },
        transfer: vec![],
        object_pose: None,
        to_pregrasp: vec![],
        descent_allowance: None,
    };
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes/pick_place");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("scene.json"), scene.to_json()).unwrap();
    std::fs::write(dir.join("plan.json"), serde_json::to_string_pretty(&plan).unwrap()).unwrap();
    // What the planner sees of it (`jpp demo`): the clouds of one camera per table.
    let seen = jpp_sim::bridge::observe(&scene, "target", "place", 7).unwrap();
    jpp_sim::cloud::write_ply(&dir.join("object.ply"), &seen.object).unwrap();
    jpp_sim::cloud::write_ply(&dir.join("place.ply"), &seen.place).unwrap();
    jpp_sim::cloud::write_ply(&dir.join("grasp.ply"), seen.grasp.as_ref().unwrap()).unwrap();
    let t = seen.table;
    let planning = serde_json::json!({
        "about": "jpp demo: move the sugar box (object.ply) to the place table; clouds rendered by jpp-sim from scene.json",
        "table": [t.min[0], t.min[1], t.max[0], t.max[1], t.z],
        "task": "target:0.45,0.30,0.0875,0",
    });
    std::fs::write(dir.join("planning.json"), serde_json::to_string_pretty(&planning).unwrap()).unwrap();
    println!("wrote {}", dir.display());
}
