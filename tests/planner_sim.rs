//! The planner end to end: clouds rendered by jpp-sim, a plan, its
//! independent re-check, and its execution in physics.
#![allow(clippy::unwrap_used)]

use std::path::Path;

use jpp_core::planner::{Planner, PlannerKind, PlannerOptions, Task};
use jpp_sim::arm::ArmModel;
use jpp_sim::bridge::{exec_plan, observe};
use jpp_sim::exec::{Thresholds, execute};
use jpp_sim::hand::HandModel;
use jpp_sim::scene::Scene;
use jpp_sim::world::SimParams;
use nalgebra::Point3;

fn bundled_scene() -> Scene {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/scenes/pick_place/scene.json");
    Scene::from_json(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn smoke() {
    let scene = bundled_scene();
    let input = observe(&scene, "target", "place", 1).unwrap();
    println!("object {} place {} grasp {}", input.object.len(), input.place.len(), input.grasp.as_ref().unwrap().len());
    let planner = Planner::bundled().unwrap();
    let task = Task::Target { position: Point3::new(0.45, 0.3, 0.09), yaw: 0.0, yaw_weight: 0.01 };
    for kind in PlannerKind::ALL {
        let plan = planner.plan(&input, &task, kind, &PlannerOptions::default()).unwrap();
        println!(
            "{}: {} {} F={:.3} H={:.4} G={:.3} starts {}/{} t={:?}",
            kind.name(),
            plan.status.name(),
            plan.reason,
            plan.grasp_probability,
            plan.place_cost,
            plan.place_likelihood,
            plan.feasible_starts,
            plan.starts,
            plan.timings
        );
        let frame = jpp_core::grasp::ObjectFrame::from_cloud(&input.object).unwrap();
        let v = jpp_core::grasp::GraspConfig::from_world(&frame, &plan.grasp_palm, plan.preshape).to_vector();
        println!("   grasp in O: {:?}", v.map(|x| (x * 1000.0).round() / 1000.0));
        if plan.succeeded() {
            let ex = exec_plan(&plan, "target").unwrap();
            let out = execute(
                &scene,
                &ex,
                &HandModel::bundled().unwrap(),
                &ArmModel::bundled().unwrap(),
                &SimParams::default(),
                &Thresholds::default(),
            )
            .unwrap();
            for ph in &out.phases {
                println!(
                    "     {} t={:.2} palm {:?} obj {:?}",
                    ph.phase,
                    ph.time,
                    ph.palm.position.map(|x| (x * 1000.0).round() / 1000.0),
                    ph.object.position.map(|x| (x * 1000.0).round() / 1000.0)
                );
            }
            println!(
                "     planned obj {:?} palm {:?}",
                (plan.place_transform * scene.objects[0].pose.iso()).translation.vector.as_slice(),
                plan.place_palm.translation.vector.as_slice()
            );
            println!(
                "   exec success={} grasp={} place={:?} arm={:?}",
                out.success,
                out.grasp.reason,
                out.place.as_ref().map(|p| (&p.reason, p.position_error)),
                out.arm.collisions
            );
        }
    }
}
