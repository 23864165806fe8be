//! The planner end to end: clouds rendered by jpp-sim from a scene the
//! planner never sees, plans from every planner, an independent re-check
//! of each plan, the tasks' costs, joint against sequential, failures, and
//! a plan executed in physics.
#![allow(clippy::unwrap_used)]

use std::path::Path;

use jpp_core::planner::{
    HandArm, Plan, PlanStatus, Planner, PlannerKind, PlannerOptions, Scene as Clouds, SpherePoses, Table, Task,
};
use jpp_core::robot::{Chain, RobotModel};
use jpp_sim::arm::ArmModel;
use jpp_sim::bench::observe_seed;
use jpp_sim::bridge::{exec_plan, observe};
use jpp_sim::exec::{Thresholds, execute};
use jpp_sim::hand::HandModel;
use jpp_sim::object::ycb_like;
use jpp_sim::pose::Pose;
use jpp_sim::scene::{Scene, SceneObject, default_tables};
use jpp_sim::world::SimParams;
use nalgebra::{Isometry3, Point3, Vector3};

fn bundled_scene() -> Scene {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/scenes/pick_place/scene.json");
    Scene::from_json(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// A scene with `object` on the pick table and `place` objects (name, x, y) on the place table.
fn scene_with(object: &str, place: &[(&str, f64, f64)]) -> Scene {
    let lib = ycb_like();
    let obj = |id: String, table: &str, name: &str, x: f64, y: f64| SceneObject {
        id,
        table: table.into(),
        object: lib.iter().find(|o| o.name == name).unwrap().clone(),
        pose: Pose::from_iso(&Isometry3::new(Vector3::new(x, y, 0.0), Vector3::zeros())),
    };
    let mut objects = vec![obj("target".into(), "pick", object, 0.5, -0.4)];
    for (k, (name, x, y)) in place.iter().enumerate() {
        objects.push(obj(format!("clutter{k}"), "place", name, *x, *y));
    }
    Scene { robot_base: Pose::default(), tables: default_tables(), objects, target: Some("target".into()) }
}

fn target(x: f64, y: f64) -> Task {
    Task::Target { position: Point3::new(x, y, 0.09), yaw: 0.0, yaw_weight: 0.01 }
}

fn plan(clouds: &Clouds, task: &Task, kind: PlannerKind) -> Plan {
    Planner::bundled().unwrap().plan(clouds, task, kind, &PlannerOptions::default()).unwrap()
}

/// Points of the clouds above the table: what the placed object must miss.
fn clutter(points: &[Point3<f64>], table: &Table) -> Vec<Point3<f64>> {
    points.iter().filter(|p| p.z > table.z + 0.01).copied().collect()
}

fn nearest(p: &Point3<f64>, cloud: &[Point3<f64>]) -> f64 {
    cloud.iter().map(|q| (p - q).norm()).fold(f64::INFINITY, f64::min)
}

/// Checks what a plan claims with code the planner does not use: FK from
/// a freshly parsed URDF, joint limits, the object's points against the
/// table and, by brute force, against the place cloud; the motion's ends.
fn recheck(plan: &Plan, clouds: &Clouds) {
    assert_eq!(plan.status, PlanStatus::Success, "{}", plan.reason);
    let chain = fresh_chain();
    for (q, palm) in [(&plan.q_grasp, &plan.grasp_palm), (&plan.q_place, &plan.place_palm)] {
        let x = chain.tip_pose(q).unwrap();
        assert!((x.translation.vector - palm.translation.vector).norm() < 1e-9);
        assert!(x.rotation.angle_to(&palm.rotation) < 1e-9);
        for (i, v) in q.iter().enumerate() {
            assert!(*v >= chain.lower()[i] - 1e-9 && *v <= chain.upper()[i] + 1e-9, "joint {i} = {v}");
        }
    }
    let t = plan.place_palm * plan.grasp_palm.inverse();
    assert!((t.translation.vector - plan.place_transform.translation.vector).norm() < 1e-9);
    // The object's collision points (its filled occupancy), placed.
    let model = jpp_core::planner::SceneModel::build(clouds, &Default::default()).unwrap();
    let table = clouds.table;
    let scene_points = clutter(&clouds.place, &table);
    let opts = PlannerOptions::default();
    assert!(
        [opts.object_clearance, opts.fallback_clearance].contains(&plan.object_clearance),
        "planned with a clearance of {} m",
        plan.object_clearance
    );
    // SDF voxels are 5 mm: distances are exact to within half a diagonal.
    let slack = 0.005;
    for p in model.object.points.iter().map(|p| plan.place_transform * p) {
        assert!(p.x >= table.min[0] && p.x <= table.max[0] && p.y >= table.min[1] && p.y <= table.max[1], "{p:?}");
        assert!(p.z >= table.z - 1e-3, "{p:?} below the table");
        let d = nearest(&p, &scene_points);
        assert!(d >= plan.object_clearance - slack, "placed point {p:?} is {d:.4} m from the place cloud");
    }
    // The placed object stays upright for an upright task.
    let up = plan.place_transform.rotation * Vector3::z();
    assert!(up.z > 0.999, "{up:?}");
    for m in &plan.margins {
        assert!(m.margin >= -opts.feasibility_tolerance, "{} missed by {}", m.name, -m.margin);
    }
    // The motion: the named segments in order, continuous, starting at
    // home, through the grasp and the place, within the velocity limit.
    let names: Vec<&str> = plan.trajectory.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["to_pregrasp", "approach", "lift", "transfer", "descend", "retreat"]);
    let home = Planner::bundled().unwrap().robot().home.clone();
    let first = &plan.trajectory[0].positions[0];
    assert!(first.iter().zip(&home).all(|(a, b)| (a - b).abs() < 1e-9));
    let end_of = |name: &str| plan.trajectory.iter().find(|s| s.name == name).unwrap().positions.last().unwrap();
    assert!(end_of("approach").iter().zip(&plan.q_grasp).all(|(a, b)| (a - b).abs() < 1e-9));
    assert!(end_of("descend").iter().zip(&plan.q_place).all(|(a, b)| (a - b).abs() < 1e-9));
    // The open hand on its way to the pre-grasp stays off the object's seen
    // points (brute force; the planner checks its SDF model of the object).
    let hand = hand_clearance_to_the_pregrasp(plan, clouds);
    assert!(hand >= -slack, "on the way to the pre-grasp a hand sphere is {:.4} m into the object's points", -hand);
    // The way down below the place, as far as the plan says it is clear:
    // the arm's and the hand's spheres off the clutter's points (brute
    // force; the planner checks its SDFs).
    assert!((0.0..=opts.descent_allowance).contains(&plan.descent_allowance), "{}", plan.descent_allowance);
    let below = clearance_below_the_place(plan, clouds);
    assert!(below >= -slack, "below the place a robot sphere is {:.4} m into the clutter's points", -below);
    let mut last: Option<(f64, &Vec<f64>)> = None;
    for s in &plan.trajectory {
        for (t, q) in s.times.iter().zip(&s.positions) {
            if let Some((t0, q0)) = last {
                assert!(*t >= t0);
                let dq = q.iter().zip(q0).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                assert!(dq <= opts.max_velocity * (t - t0) + 1e-9, "{}: {dq} rad in {} s", s.name, t - t0);
            }
            last = Some((*t, q));
        }
    }
}

/// The least clearance of the open hand's spheres from the object's seen
/// points (metres; negative: a sphere reaches into them) over every
/// position of the way to the pre-grasp; by brute force.
fn hand_clearance_to_the_pregrasp(plan: &Plan, clouds: &Clouds) -> f64 {
    let robot = HandArm::bundled(Isometry3::identity()).unwrap();
    let mut sp = SpherePoses::default();
    let mut least = f64::INFINITY;
    for s in plan.trajectory.iter().filter(|s| s.name == "to_pregrasp") {
        for q in &s.positions {
            robot.spheres(q, plan.preshape, &mut sp).unwrap();
            for (i, c) in sp.centers.iter().enumerate().filter(|(i, _)| robot.on_hand[*i]) {
                least = least.min(nearest(c, &clouds.object) - robot.radii()[i]);
            }
        }
    }
    least
}

/// The least clearance of the robot's spheres from the place clutter's
/// points (the place cloud above its table; metres) with the palm
/// lowered straight down from the place by up to the plan's descent
/// allowance, in millimetre steps, IK followed down from the place
/// configuration; by brute force.
fn clearance_below_the_place(plan: &Plan, clouds: &Clouds) -> f64 {
    let robot = HandArm::bundled(Isometry3::identity()).unwrap();
    let clutter_points = clutter(&clouds.place, &clouds.table);
    let mut sp = SpherePoses::default();
    let mut q = plan.q_place.clone();
    let mut least = f64::INFINITY;
    let steps = (plan.descent_allowance / 1e-3).round() as usize;
    for k in 0..=steps {
        let x = nalgebra::Translation3::new(0.0, 0.0, -(k as f64) * 1e-3) * plan.place_palm;
        q = robot.ik(&x, &q, 3, 1).unwrap();
        robot.spheres(&q, plan.preshape, &mut sp).unwrap();
        for (c, r) in sp.centers.iter().zip(robot.radii()) {
            least = least.min(nearest(c, &clutter_points) - r);
        }
    }
    least
}

/// The bundled arm's chain from a freshly parsed URDF, independent of the planner's.
fn fresh_chain() -> Chain {
    let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/robots/iiwa7_reflex/iiwa7_reflex.urdf");
    Chain::new(&RobotModel::from_urdf_file(&urdf, &[]).unwrap(), "iiwa_link_0", "reflex_palm").unwrap()
}

/// How far the transfer's palm rises above the higher of its two ends
/// (metres), by a freshly parsed chain's forward kinematics.
fn transfer_rise(plan: &Plan) -> f64 {
    let chain = fresh_chain();
    let transfer = plan.trajectory.iter().find(|s| s.name == "transfer").unwrap();
    let z_of = |q: &Vec<f64>| chain.tip_pose(q).unwrap().translation.z;
    let ends = z_of(&transfer.positions[0]).max(z_of(transfer.positions.last().unwrap()));
    transfer.positions.iter().map(z_of).fold(f64::NEG_INFINITY, f64::max) - ends
}

#[test]
fn every_planner_plans_the_bundled_scene_and_the_plans_recheck() {
    let scene = bundled_scene();
    let clouds = observe(&scene, "target", "place", 1).unwrap();
    let task = target(0.45, 0.3);
    let mut rises = Vec::new();
    for kind in PlannerKind::ALL {
        let p = plan(&clouds, &task, kind);
        recheck(&p, &clouds);
        assert!(p.grasp_probability > 0.0 && p.grasp_probability <= 1.0);
        assert!(p.place_likelihood > 0.0 && p.place_likelihood <= 1.0);
        let t = p.timings;
        assert!(t.total >= t.sdf + t.priors + t.solve + t.motion - 1e-6);
        // The local solves it made, against the count its options give (a
        // retry at the fallback clearance makes as many again; sampling
        // counts its sampled pairs instead).
        let opts = PlannerOptions::default();
        let attempts = if p.object_clearance == opts.object_clearance { 1 } else { 2 };
        if kind != PlannerKind::Sampling {
            assert!(
                p.starts > 0 && p.starts <= attempts * opts.max_local_solves(kind),
                "{kind:?}: {} starts",
                p.starts
            );
        }
        // The JSON carries the same numbers, poses as in `jpp fk`.
        let j = p.to_json();
        assert_eq!(j["status"], "success");
        assert_eq!(j["planner"], kind.name());
        assert_eq!(j["q_grasp"].as_array().unwrap().len(), 7);
        assert_eq!(j["place_transform"]["quaternion"].as_array().unwrap().len(), 4);
        rises.push(transfer_rise(&p));
    }
    // The transfer goes up `transfer_clearance` and over where the arm can
    // (it falls back to a straight line, then RRT-Connect, where it cannot:
    // the joint plan's place here is one such).
    let clearance = PlannerOptions::default().transfer_clearance;
    assert!(rises.iter().filter(|r| **r >= clearance - 1e-6).count() >= 2, "{rises:?}");
    // The fewest placement tries there are still give the joint solve starts of
    // its own (it takes half a sequential start's: 1 / 2 was once 0 and
    // every plan "unreachable").
    let one = PlannerOptions { place_tries: 1, staged_start: false, ..PlannerOptions::default() };
    let p = Planner::bundled().unwrap().plan(&clouds, &task, PlannerKind::Joint, &one).unwrap();
    assert_eq!(p.status, PlanStatus::Success, "{}", p.reason);
}

/// The object's collision points (its filled occupancy) in the palm frame
/// of the plan's grasp: what the hand carries.
fn carried_points(plan: &Plan, clouds: &Clouds) -> Vec<Point3<f64>> {
    let model = jpp_core::planner::SceneModel::build(clouds, &Default::default()).unwrap();
    model.object.points.iter().map(|p| plan.grasp_palm.inverse() * p).collect()
}

/// The closest the carried object's collision points come to `cloud`
/// along the transfer (brute force, fresh FK), leaving out the columns
/// within `ends` (metres, horizontally) of the palm at either end, where
/// the object rises from and comes down beside its neighbours.
fn transfer_clearance_of(plan: &Plan, clouds: &Clouds, cloud: &[Point3<f64>], ends: f64) -> f64 {
    let chain = fresh_chain();
    let in_palm = carried_points(plan, clouds);
    let transfer = plan.trajectory.iter().find(|s| s.name == "transfer").unwrap();
    let palm = |q: &Vec<f64>| chain.tip_pose(q).unwrap();
    let (a, b) = (palm(&transfer.positions[0]), palm(transfer.positions.last().unwrap()));
    let mut best = f64::INFINITY;
    for q in &transfer.positions {
        let x = palm(q);
        let off = |e: &Isometry3<f64>| (x.translation.vector - e.translation.vector).xy().norm();
        if off(&a).min(off(&b)) < ends {
            continue;
        }
        for p in &in_palm {
            best = best.min(nearest(&(x * p), cloud));
        }
    }
    best
}

#[test]
fn the_transfer_carries_the_object_clear_of_tall_clutter_on_the_way() {
    // A 25 cm chips can stands between the pick table and the place: the
    // carried sugar box passes it with `carry_clearance` to spare, where
    // without that clearance it skims it.
    let scene = scene_with("sugar_box", &[("chips_can", 0.5, 0.2)]);
    let clouds = observe(&scene, "target", "place", 3).unwrap();
    let task = target(0.5, 0.45);
    let cloud = clutter(&clouds.place, &clouds.table);
    let ramp = 0.05;
    let with = |carry_clearance: f64| {
        let opts = PlannerOptions { carry_clearance, ..PlannerOptions::default() };
        let p = Planner::bundled().unwrap().plan(&clouds, &task, PlannerKind::Joint, &opts).unwrap();
        assert!(p.succeeded(), "{}", p.reason);
        transfer_clearance_of(&p, &clouds, &cloud, ramp)
    };
    let clearance = PlannerOptions::default().carry_clearance;
    let (kept, skimmed) = (with(clearance), with(0.0));
    println!("carried object's clearance on the transfer: {kept:.4} m, {skimmed:.4} m without carry_clearance");
    // SDF voxels are 5 mm: distances are exact to within half a diagonal.
    assert!(kept >= clearance - 0.005, "{kept}");
    assert!(skimmed < clearance - 0.005, "the can is not in the way: {skimmed}");
}

/// Executes the plan for object `id` in jpp-sim with the bundled hand and
/// arm and the default physics and thresholds.
fn execute_in_sim(scene: &Scene, plan: &Plan, id: &str) -> jpp_sim::exec::ExecOutcome {
    let exec = exec_plan(plan, id).unwrap();
    // The plan's JSON (as `jpp plan` writes it, read by `jpp-sim exec
    // --jpp-plan`) gives jpp-sim the same plan: the way to the pre-grasp
    // and the transfer's via points too.
    assert!(!exec.to_pregrasp.is_empty());
    assert_eq!(jpp_sim::bridge::exec_plan_json(&plan.to_json(), id).unwrap(), exec);
    execute(
        scene,
        &exec,
        &HandModel::bundled().unwrap(),
        &ArmModel::bundled().unwrap(),
        &SimParams::default(),
        &Thresholds::default(),
    )
    .unwrap()
}

/// Along the transfer (fresh FK at every timed sample): the carried
/// object's largest tilt from its upright at the grasp (radians), and the
/// lowest of its collision points (metres).
fn transfer_tilt_and_low_point(plan: &Plan, clouds: &Clouds) -> (f64, f64) {
    let chain = fresh_chain();
    let in_palm = carried_points(plan, clouds);
    let transfer = plan.trajectory.iter().find(|s| s.name == "transfer").unwrap();
    let (mut tilt, mut low) = (0.0f64, f64::INFINITY);
    for q in &transfer.positions {
        let x = chain.tip_pose(q).unwrap();
        let up = x.rotation * plan.grasp_palm.rotation.inverse() * Vector3::z();
        tilt = tilt.max(up.z.clamp(-1.0, 1.0).acos());
        low = in_palm.iter().map(|p| (x * p).z).fold(low, f64::min);
    }
    (tilt, low)
}

#[test]
fn the_transfer_keeps_the_carried_object_upright_and_above_the_pick_table() {
    // Trial 5 of the unreachable-target suite, seed 7: the object goes from
    // the pick table's near corner to the place table's far one. Its
    // fingertip grasp holds it upright but let it slip when an unconstrained
    // joint-space transfer swung it 68° sideways; a joint-space path kept
    // level but blind to the pick table took it through that table.
    let (scene, steps) = jpp_sim::bench::trial_scene(jpp_sim::bench::Suite::UnreachableTarget, 5, 7).unwrap();
    let (id, task) = &steps[0];
    let clouds = observe(&scene, id, "place", observe_seed(7, 5, 0)).unwrap();
    // The pick surface: the object's lowest seen point.
    let floor = clouds.object.iter().map(|p| p.z).fold(f64::INFINITY, f64::min).min(clouds.table.z);
    // With the carried object kept within 30° of upright, and with the
    // defaults (tilt free: this plan's RRT-Connect transfer swings it past
    // 60°, which is what the option is for). Both keep above the floor.
    let level = 30f64.to_radians();
    for carry_tilt in [level, PlannerOptions::default().carry_tilt] {
        let opts = PlannerOptions { carry_tilt, ..PlannerOptions::default() };
        let p = Planner::bundled().unwrap().plan(&clouds, task, PlannerKind::Joint, &opts).unwrap();
        recheck(&p, &clouds);
        let (tilt, low) = transfer_tilt_and_low_point(&p, &clouds);
        println!("transfer: tilt up to {:.1}°, lowest point {low:.4} m (floor {floor:.4} m)", tilt.to_degrees());
        if carry_tilt == level {
            assert!(tilt <= level, "tilted {:.1}° (carry_tilt {carry_tilt})", tilt.to_degrees());
        }
        assert!(low >= floor - 1e-9, "the object dips to {low} below {floor}");
    }
}

/// Along the transfer (fresh FK at every timed sample): how far the palm
/// moves (metres) and how far it turns (radians, summed); and the straight
/// distance and the turn between the transfer's two ends.
fn transfer_palm_travel(plan: &Plan) -> ([f64; 2], [f64; 2]) {
    let chain = fresh_chain();
    let transfer = plan.trajectory.iter().find(|s| s.name == "transfer").unwrap();
    let palms: Vec<Isometry3<f64>> = transfer.positions.iter().map(|q| chain.tip_pose(q).unwrap()).collect();
    let (mut moved, mut turned) = (0.0, 0.0);
    for w in palms.windows(2) {
        moved += (w[1].translation.vector - w[0].translation.vector).norm();
        turned += w[0].rotation.angle_to(&w[1].rotation);
    }
    let (a, b) = (palms[0], palms[palms.len() - 1]);
    ([moved, turned], [(b.translation.vector - a.translation.vector).norm(), a.rotation.angle_to(&b.rotation)])
}

#[test]
fn a_transfer_between_far_ik_branches_goes_the_short_way_and_places_the_object() {
    // Trial 8 of clutter-pack (seed 1) and trial 12 of unreachable-target
    // (seed 11): the solve put the place configuration on another branch of
    // the arm's IK than the lift's (the wrist flipped, joints 2-5 rad
    // apart). The straight joint-space edge between them was free and was
    // taken: it swung the palm 1.9 m and turned it 5.4 rad to cover 0.84 m
    // and 1.6 rad, and 1.4 m and 4.9 rad for 1.0 m and 0.02 rad; both
    // bottles fell out of the hand on the way.
    use jpp_sim::bench::Suite;
    let planner = Planner::bundled().unwrap();
    for (suite, k, seed) in [(Suite::ClutterPack, 8, 1u64), (Suite::UnreachableTarget, 12, 11)] {
        let (scene, steps) = jpp_sim::bench::trial_scene(suite, k, seed).unwrap();
        let (id, task) = &steps[0];
        let clouds = observe(&scene, id, "place", observe_seed(seed, k, 0)).unwrap();
        let p = planner.plan(&clouds, task, PlannerKind::Joint, &PlannerOptions::default()).unwrap();
        assert!(p.succeeded(), "{}", p.reason);
        recheck(&p, &clouds);
        // The case this covers: no straight palm line, a searched transfer.
        let transfer = p.trajectory.iter().find(|s| s.name == "transfer").unwrap();
        assert!(!transfer.cartesian, "the transfer is a straight line now: the test no longer covers a searched one");
        let ([moved, turned], [distance, turn]) = transfer_palm_travel(&p);
        println!(
            "{} trial {k}: the palm moves {moved:.3} m for {distance:.3} m and turns {turned:.2} rad for {turn:.2} rad",
            suite.name()
        );
        assert!(moved <= 1.5 * distance, "the palm moves {moved:.3} m for {distance:.3} m");
        assert!(turned <= turn + 1.0, "the palm turns {turned:.2} rad for {turn:.2} rad");
        let out = execute_in_sim(&scene, &p, id);
        assert!(out.grasp.success, "grasp: {}", out.grasp.reason);
        let place = out.place.unwrap();
        assert!(place.success, "place: {}", place.reason);
    }
}

#[test]
fn a_joint_plan_executes_in_physics() {
    let scene = bundled_scene();
    let clouds = observe(&scene, "target", "place", 1).unwrap();
    let p = plan(&clouds, &target(0.45, 0.3), PlannerKind::Joint);
    let out = execute_in_sim(&scene, &p, "target");
    assert!(out.grasp.success, "grasp: {}", out.grasp.reason);
    let place = out.place.unwrap();
    assert!(place.success, "place: {} ({:.3} m off)", place.reason, place.position_error);
    assert!(out.arm.collisions.is_empty() && out.arm.unreachable == 0, "{:?}", out.arm);
}

#[test]
fn joint_planning_does_better_than_sequential_when_the_target_is_out_of_reach() {
    // The first six unreachable-target trials of seed 1: the target at the
    // place table's far corner, beyond the arm's reach. The grasp that
    // scores best alone can leave the arm short of any placement near it;
    // planning both together trades some grasp score for reach. Per scene
    // either may place nearer; over the six, joint finds more plans and a
    // higher summed task likelihood (Eq. 6, 0 without a plan: the paper's
    // Fig. 8 metric at the planned pose). And on every scene where both
    // plan at the same object clearance, joint's objective is no worse
    // than sequential's: the two-stage solution is one of its candidates
    // (`PlannerOptions::staged_start`; without it joint ended worse on its
    // own objective in most of jpp-sim's unreachable-target trials).
    let planner = Planner::bundled().unwrap();
    let opts = PlannerOptions::default();
    let (mut found, mut likelihood) = ([0usize; 2], [0.0f64; 2]);
    let mut compared = 0;
    for k in 0..6 {
        let (scene, steps) = jpp_sim::bench::trial_scene(jpp_sim::bench::Suite::UnreachableTarget, k, 1).unwrap();
        let (id, task) = &steps[0];
        let clouds = observe(&scene, id, "place", observe_seed(1, k, 0)).unwrap();
        let mut plans = Vec::new();
        for (i, kind) in [PlannerKind::Joint, PlannerKind::Sequential].into_iter().enumerate() {
            let p = planner.plan(&clouds, task, kind, &opts).unwrap();
            if p.succeeded() {
                recheck(&p, &clouds);
                found[i] += 1;
                likelihood[i] += p.place_likelihood;
            }
            plans.push(p);
        }
        let (j, s) = (&plans[0], &plans[1]);
        if j.succeeded() && s.succeeded() && j.object_clearance == s.object_clearance {
            compared += 1;
            assert!(
                j.objective <= s.objective + 1e-9,
                "trial {k}: joint's objective {:.4} is worse than sequential's {:.4}",
                j.objective,
                s.objective
            );
        }
    }
    assert!(compared >= 3, "only {compared} scenes where both planned at the same clearance");
    println!(
        "plans joint {} sequential {}; likelihood joint {:.3} sequential {:.3}",
        found[0], found[1], likelihood[0], likelihood[1]
    );
    assert!(found[0] >= found[1], "plans: joint {} sequential {}", found[0], found[1]);
    assert!(likelihood[0] > likelihood[1], "likelihood: joint {:.3} sequential {:.3}", likelihood[0], likelihood[1]);
}

#[test]
fn each_task_cost_moves_the_placement_its_way() {
    let scene = bundled_scene();
    let clouds = observe(&scene, "target", "place", 1).unwrap();
    let xy = |p: &Plan| p.object_pose.translation.vector.xy();
    // Target: two targets in free space, each plan ends nearer its own.
    let (a, b) = (nalgebra::Vector2::new(0.33, 0.2), nalgebra::Vector2::new(0.5, 0.33));
    let pa = plan(&clouds, &target(a.x, a.y), PlannerKind::Joint);
    let pb = plan(&clouds, &target(b.x, b.y), PlannerKind::Joint);
    assert!(pa.succeeded() && pb.succeeded(), "{} / {}", pa.reason, pb.reason);
    assert!((xy(&pa) - a).norm() < 0.05 && (xy(&pb) - b).norm() < 0.05, "{:?} {:?}", xy(&pa), xy(&pb));
    // Packing: the bounding box of the table's objects with the placed one
    // is smaller than with the object at the far free corner.
    let table = clouds.table;
    let scene_points = clutter(&clouds.place, &table);
    let model = jpp_core::planner::SceneModel::build(&clouds, &Default::default()).unwrap();
    let area = |p: &Plan| {
        let pts: Vec<Point3<f64>> = model.object.points.iter().map(|q| p.place_transform * q).collect();
        let all: Vec<&Point3<f64>> = scene_points.iter().chain(&pts).collect();
        let (x0, x1) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| (l.min(p.x), h.max(p.x)));
        let (y0, y1) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| (l.min(p.y), h.max(p.y)));
        (x1 - x0) * (y1 - y0)
    };
    // The paper's 15 : 1 weighting, so that the task term dominates the
    // grasp's (the default, 1, trades some packing for a surer grasp).
    let strong = PlannerOptions { place_weight: 15.0, ..PlannerOptions::default() };
    let plan_strong =
        |task: &Task| Planner::bundled().unwrap().plan(&clouds, task, PlannerKind::Joint, &strong).unwrap();
    let packed = plan_strong(&Task::Pack);
    let corner = plan_strong(&target(0.3, 0.12));
    assert!(packed.succeeded() && corner.succeeded(), "{} / {}", packed.reason, corner.reason);
    println!("bounding box: packed {:.4} m², corner {:.4} m²", area(&packed), area(&corner));
    assert!(area(&packed) < area(&corner) - 0.005);
    // Inline: onto the line y = 0.3 (angle 0 through (0.5, 0.3)).
    let inline = plan(&clouds, &Task::Inline { point: [0.5, 0.3], angle: 0.0 }, PlannerKind::Joint);
    assert!(inline.succeeded(), "{}", inline.reason);
    assert!((xy(&inline).y - 0.3).abs() < 0.01, "{:?}", xy(&inline));
}

#[test]
fn stacking_puts_the_object_on_top() {
    // A Rubik's cube onto the coffee can (0.139 m tall) at (0.5, 0.35).
    let scene = scene_with("rubiks_cube", &[("coffee_can", 0.5, 0.35)]);
    let clouds = observe(&scene, "target", "place", 2).unwrap();
    let p = plan(&clouds, &Task::Stack { xy: [0.5, 0.35] }, PlannerKind::Joint);
    assert!(p.succeeded(), "{}", p.reason);
    let model = jpp_core::planner::SceneModel::build(&clouds, &Default::default()).unwrap();
    let placed: Vec<Point3<f64>> = model.object.points.iter().map(|q| p.place_transform * q).collect();
    let bottom = placed.iter().map(|q| q.z).fold(f64::INFINITY, f64::min);
    let c = p.object_pose.translation.vector;
    println!("stacked: bottom {bottom:.3} m, centre ({:.3}, {:.3})", c.x, c.y);
    assert!((bottom - 0.139).abs() < 0.025, "bottom at {bottom}");
    assert!((c.xy() - nalgebra::Vector2::new(0.5, 0.35)).norm() < 0.03);
    // On a face, not on an edge: one of its frame axes is vertical.
    let r = p.object_pose.rotation.to_rotation_matrix().into_inner();
    let nearest = (0..3).map(|j| r[(2, j)].abs()).fold(0.0, f64::max).min(1.0).acos().to_degrees();
    assert!(nearest < 1.0, "{nearest:.2}° from resting on a face");
}

#[test]
fn a_table_with_no_room_is_infeasible_and_says_what_is_in_the_way() {
    let scene = bundled_scene();
    let mut clouds = observe(&scene, "target", "place", 1).unwrap();
    // A crate covering the whole table, 20 cm tall: its top face, seen.
    let t = clouds.table;
    clouds.place.clear();
    clouds.place_labels = None; // A cloud of our own: no segmentation.
    for i in 0..=50 {
        for j in 0..=50 {
            let (x, y) = (
                t.min[0] + (t.max[0] - t.min[0]) * i as f64 / 50.0,
                t.min[1] + (t.max[1] - t.min[1]) * j as f64 / 50.0,
            );
            clouds.place.push(Point3::new(x, y, 0.2));
        }
    }
    let p = plan(&clouds, &target(0.5, 0.35), PlannerKind::Joint);
    assert_eq!(p.status, PlanStatus::Infeasible, "{}", p.reason);
    assert!(p.reason.contains("clearance by"), "{}", p.reason);
    assert!(p.reason.contains("nor with the fallback clearance of 0.01 m"), "{}", p.reason);
    assert_eq!(p.object_clearance, PlannerOptions::default().object_clearance, "the first attempt's");
    assert!(p.margins.iter().any(|m| m.margin < 0.0));
}

#[test]
fn a_gap_too_narrow_for_the_clearance_is_planned_with_the_fallback_clearance() {
    // Two 8 cm walls fill the place table but for a channel 10.5 cm wide
    // along y at x = 0.5: a Rubik's cube (5.7 cm) fits it with 1 cm to
    // spare, not with 3 cm. Seen as the walls' tops and inner faces.
    let scene = scene_with("rubiks_cube", &[]);
    let mut clouds = observe(&scene, "target", "place", 3).unwrap();
    let t = clouds.table;
    let (half, h) = (0.0525, 0.08);
    clouds.place.clear();
    clouds.place_labels = None; // A cloud of our own: no segmentation.
    for j in 0..=50 {
        let y = t.min[1] + (t.max[1] - t.min[1]) * j as f64 / 50.0;
        for i in 0..=20 {
            let a = 0.2 * i as f64 / 20.0;
            clouds.place.push(Point3::new(0.5 - half - a, y, h));
            clouds.place.push(Point3::new(0.5 + half + a, y, h));
        }
        for k in 0..=16 {
            let z = h * k as f64 / 16.0;
            clouds.place.push(Point3::new(0.5 - half, y, z));
            clouds.place.push(Point3::new(0.5 + half, y, z));
        }
    }
    let planner = Planner::bundled().unwrap();
    let task = target(0.5, 0.35);
    let strict = PlannerOptions { fallback_clearance: 0.0, ..Default::default() };
    let p = planner.plan(&clouds, &task, PlannerKind::Joint, &strict).unwrap();
    assert_eq!(p.status, PlanStatus::Infeasible, "{}", p.reason);
    assert_eq!(p.object_clearance, strict.object_clearance);
    let p = plan(&clouds, &task, PlannerKind::Joint);
    recheck(&p, &clouds);
    assert_eq!(p.object_clearance, PlannerOptions::default().fallback_clearance);
    let x = p.object_pose.translation.x;
    assert!((x - 0.5).abs() < 0.015, "the cube's centre at x = {x:.3}, not in the channel");
}

#[test]
fn bad_clouds_are_errors_and_an_object_out_of_reach_is_unreachable() {
    let scene = bundled_scene();
    let clouds = observe(&scene, "target", "place", 1).unwrap();
    let planner = Planner::bundled().unwrap();
    let opts = PlannerOptions::default();
    let mut nan = clouds.clone();
    nan.object[3].x = f64::NAN;
    let e = planner.plan(&nan, &Task::Pack, PlannerKind::Joint, &opts).unwrap_err();
    assert!(e.to_string().contains("object cloud has a non-finite point at index 3"), "{e}");
    let mut empty = clouds.clone();
    empty.object.clear();
    let e = planner.plan(&empty, &Task::Pack, PlannerKind::Joint, &opts).unwrap_err();
    assert!(e.to_string().contains("object cloud is empty"), "{e}");
    // Options and a table that leave nothing to plan are errors too.
    let zero = PlannerOptions { grasp_starts: 0, ..PlannerOptions::default() };
    let e = planner.plan(&clouds, &Task::Pack, PlannerKind::Joint, &zero).unwrap_err();
    assert!(e.to_string().contains("grasp_starts must be at least 1"), "{e}");
    let mut narrow = clouds.clone();
    narrow.table.max[0] = narrow.table.min[0] + 0.06;
    let e = planner.plan(&narrow, &Task::Pack, PlannerKind::Joint, &opts).unwrap_err();
    assert!(e.to_string().contains("leaves no room inside the footprint margin"), "{e}");
    // Sizes that would not fit in memory, or overflow: errors, not aborts.
    for (o, what) in [
        (PlannerOptions { prior_cell: 1e-9, ..PlannerOptions::default() }, "prior_cell"),
        // A millimetre grid, or clearances wider than the table: the
        // footprint prior's cell-by-cell work, hours or terabytes.
        (PlannerOptions { prior_cell: 1e-3, ..PlannerOptions::default() }, "prior_cell"),
        (PlannerOptions { object_clearance: 100.0, ..PlannerOptions::default() }, "object_clearance must be at most"),
        (PlannerOptions { hand_clearance: 50.0, ..PlannerOptions::default() }, "hand_clearance must be at most"),
        (PlannerOptions { grasp_samples: 1 << 40, ..PlannerOptions::default() }, "grasp_samples"),
        // A backoff of 1000 km walked in 5 mm steps per sample: a hang.
        (PlannerOptions { grasp_backoff: 1e6, ..PlannerOptions::default() }, "grasp_backoff must be at most"),
        // A percentage for a probability: no grasp can meet it.
        (PlannerOptions { min_grasp_probability: 60.0, ..PlannerOptions::default() }, "a probability below 1"),
        // A motion step no search could take across the arm's limits: a hang, before.
        (
            PlannerOptions {
                motion: jpp_core::motion::MotionOptions { step: 1e-9, ..Default::default() },
                ..PlannerOptions::default()
            },
            "too fine",
        ),
        // A start of the wrong length: said so, not "outside the joint limits".
        (PlannerOptions { start: Some(vec![0.0; 6]), ..PlannerOptions::default() }, "start configuration"),
        // Checked before the solve, not after it, when the motion is planned.
        (
            PlannerOptions {
                motion: jpp_core::motion::MotionOptions { step: 0.0, ..Default::default() },
                ..PlannerOptions::default()
            },
            "motion.step",
        ),
    ] {
        let e = planner.plan(&clouds, &Task::Pack, PlannerKind::Joint, &o).unwrap_err();
        assert!(e.to_string().contains(what), "{e}");
    }
    // "As many starts as there are" must not overflow a product of counts.
    let all = PlannerOptions { grasp_starts: usize::MAX, plan_motion: false, ..PlannerOptions::default() };
    assert!(planner.plan(&clouds, &Task::Pack, PlannerKind::Sequential, &all).is_ok());
    // An arm with a continuous joint: the motion planner cannot sample it,
    // which is said before the solve; without the motion it plans.
    let mut model = RobotModel::bundled().unwrap();
    let j = model.joint("iiwa_joint_7").unwrap();
    (model.joints[j].lower, model.joints[j].upper) = (f64::NEG_INFINITY, f64::INFINITY);
    let robot = jpp_core::planner::HandArm::new(&model, &Default::default(), nalgebra::Isometry3::identity()).unwrap();
    let free = Planner::new(robot, std::sync::Arc::new(jpp_core::grasp::GraspModel::bundled().unwrap()));
    let e = free.plan(&clouds, &Task::Pack, PlannerKind::Joint, &opts).unwrap_err();
    assert!(e.to_string().contains("'iiwa_joint_7' has no finite limits"), "{e}");
    let no_motion = PlannerOptions { plan_motion: false, ..opts.clone() };
    let p = free.plan(&clouds, &Task::Pack, PlannerKind::Joint, &no_motion).unwrap();
    assert_eq!(p.status, PlanStatus::Success, "{}", p.reason);
    // A start a rounding error past a limit is taken as at the limit (the
    // motion planner, which allows no slack, once refused it after the solve).
    let mut start = planner.robot().home.clone();
    start[1] = planner.robot().arm().upper()[1] + 5e-10;
    let p =
        planner.plan(&clouds, &Task::Pack, PlannerKind::Joint, &PlannerOptions { start: Some(start), ..opts.clone() });
    // (A plan, or no path from there: either way the motion was planned from it.)
    let p = p.unwrap();
    assert!(matches!(p.status, PlanStatus::Success | PlanStatus::NoPath), "{:?}: {}", p.status, p.reason);
    // A task with a NaN in it is an error, not an "infeasible" plan.
    let nan_target = Task::Target { position: Point3::new(f64::NAN, 0.3, 0.05), yaw: 0.0, yaw_weight: 0.0 };
    let e = planner.plan(&clouds, &nan_target, PlannerKind::Joint, &opts).unwrap_err();
    assert!(e.to_string().contains("task target position must be finite"), "{e}");
    // The object 2 m away: no grasp is reachable, which is a plan status.
    let mut far = clouds.clone();
    for p in &mut far.object {
        p.x += 2.0;
    }
    let p = planner.plan(&far, &Task::Pack, PlannerKind::Joint, &opts).unwrap();
    assert_eq!(p.status, PlanStatus::Unreachable, "{}", p.reason);
    assert!(p.reason.contains("reachable"), "{}", p.reason);
}

/// A user's placement cost: the object's centroid as far in −x as it goes.
struct TowardsRobot;

impl jpp_core::planner::PlaceCost for TowardsRobot {
    fn name(&self) -> &str {
        "towards_robot"
    }
    fn alpha(&self) -> f64 {
        10.0
    }
    fn eval(&self, pose: &Isometry3<f64>, _points: &[Point3<f64>], grad: &mut jpp_core::planner::PoseGradient) -> f64 {
        grad.force.x += 1.0;
        pose.translation.x
    }
}

#[test]
fn a_custom_cost_steers_the_placement_and_a_deadline_times_out() {
    let scene = bundled_scene();
    let clouds = observe(&scene, "target", "place", 1).unwrap();
    let custom = plan(&clouds, &Task::Custom(std::sync::Arc::new(TowardsRobot)), PlannerKind::Joint);
    assert!(custom.succeeded(), "{}", custom.reason);
    let far = plan(&clouds, &target(0.7, 0.3), PlannerKind::Joint);
    let (xc, xf) = (custom.object_pose.translation.x, far.object_pose.translation.x);
    // The table's near edge is at x = 0.25 (+ the object's half depth and the margin).
    assert!(xc < 0.33 && xc < xf - 0.2, "custom {xc:.3}, far target {xf:.3}");
    let opts = PlannerOptions { deadline: Some(std::time::Duration::from_nanos(1)), ..Default::default() };
    let p = Planner::bundled().unwrap().plan(&clouds, &Task::Pack, PlannerKind::Joint, &opts).unwrap();
    assert_eq!(p.status, PlanStatus::Timeout);
    assert!(p.reason.contains("deadline"), "{}", p.reason);
}

#[test]
fn a_sequential_grasp_stage_cut_short_by_the_deadline_is_a_timeout() {
    // No grasp is rated 0.999: sequential's grasp stage ends infeasible.
    // Whatever the deadline, a plan reported infeasible must have ended
    // within it; one that ran past it is a timeout (before, a grasp stage
    // the deadline cut short came back "infeasible", a wrong reason).
    let scene = bundled_scene();
    let clouds = observe(&scene, "target", "place", 1).unwrap();
    let planner = Planner::bundled().unwrap();
    let strict = PlannerOptions { min_grasp_probability: 0.999, ..Default::default() };
    let free = planner.plan(&clouds, &target(0.45, 0.3), PlannerKind::Sequential, &strict).unwrap();
    assert_eq!(free.status, PlanStatus::Infeasible, "{}", free.reason);
    assert!(free.reason.contains("no grasp met"), "{}", free.reason);
    let mut in_solve = 0;
    for share in [0.2, 0.4, 0.6, 0.8, 0.95] {
        let d = std::time::Duration::from_secs_f64(free.timings.total * share);
        let opts = PlannerOptions { deadline: Some(d), ..strict.clone() };
        let p = planner.plan(&clouds, &target(0.45, 0.3), PlannerKind::Sequential, &opts).unwrap();
        match p.status {
            PlanStatus::Timeout => in_solve += (p.timings.solve > 0.0) as usize,
            PlanStatus::Infeasible => assert!(p.timings.total <= d.as_secs_f64(), "{:?} past {d:?}", p.timings),
            other => panic!("{other:?}: {}", p.reason),
        }
    }
    println!("{in_solve} of 5 deadlines passed during the solve");
}
