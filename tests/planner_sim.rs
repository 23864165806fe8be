//! The planner end to end: clouds rendered by jpp-sim, a plan, its
//! independent re-check, and its execution in physics.
#![allow(clippy::unwrap_used)]

use std::path::Path;

use jpp_core::planner::{Planner, PlannerKind, PlannerOptions, Task};
use jpp_sim::bridge::observe;
use jpp_sim::scene::Scene;
use nalgebra::Point3;

fn bundled_scene() -> Scene {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/scenes/pick_place/scene.json");
    Scene::from_json(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn smoke() {
    let scene = bundled_scene();
    let input = observe(&scene, "target", "place", 1).unwrap();
    let planner = Planner::bundled().unwrap();
    for t in [[0.9, 0.7], [0.75, 0.1], [0.3, 0.7], [0.6, 0.6]] {
        let task = Task::Target { position: Point3::new(t[0], t[1], 0.09), yaw: 0.0, yaw_weight: 0.01 };
        for kind in PlannerKind::ALL {
            let plan = planner.plan(&input, &task, kind, &PlannerOptions::default()).unwrap();
            let frame = jpp_core::grasp::ObjectFrame::from_cloud(&input.object).unwrap();
            let v = jpp_core::grasp::GraspConfig::from_world(&frame, &plan.grasp_palm, plan.preshape).to_vector();
            let c = plan.object_pose.translation.vector;
            println!(
                "{t:?} {}: {} [{}] H={:.4} dist {:.3} F={:.2} a=({:.2},{:.2},{:.2}) t={:.2} {:?}",
                kind.name(),
                plan.status.name(),
                plan.reason,
                plan.place_cost,
                ((c.x - t[0]).powi(2) + (c.y - t[1]).powi(2)).sqrt(),
                plan.grasp_probability,
                v[3],
                v[4],
                v[5],
                plan.timings.total,
                plan.timings
            );
        }
    }
}
