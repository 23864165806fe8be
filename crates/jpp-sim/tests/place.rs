//! Placement outcomes: settling, overlap, orientation, knocked clutter,
//! and a whole plan executed with the arm checked along the way.
#![allow(clippy::unwrap_used)]

use jpp_sim::arm::ArmModel;
use jpp_sim::exec::{ExecPlan, Grasp, GraspOutcome, Thresholds, Waypoint, execute, judge_place};
use jpp_sim::grasps::{HandReach, side_grasp, top_grasp};
use jpp_sim::hand::HandModel;
use jpp_sim::object::{ObjectSpec, Primitive, standard_library, ycb_like};
use jpp_sim::pose::Pose;
use jpp_sim::scene::{Scene, SceneObject, default_tables};
use jpp_sim::world::{SimParams, SimWorld};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

fn obj(name: &str) -> ObjectSpec {
    ycb_like().into_iter().find(|o| o.name == name).unwrap()
}

fn scene(objects: Vec<(&str, &str, &str, Isometry3<f64>)>) -> Scene {
    Scene {
        robot_base: Pose::default(),
        tables: default_tables(),
        objects: objects
            .into_iter()
            .map(|(id, table, name, x)| SceneObject {
                id: id.into(),
                table: table.into(),
                object: obj(name),
                pose: Pose::from_iso(&x),
            })
            .collect(),
        target: Some("target".into()),
    }
}

/// Lets the scene settle for `seconds` and judges object 0 against `planned`.
fn settle_and_judge(s: &Scene, planned: &Isometry3<f64>, seconds: f64) -> jpp_sim::exec::PlaceOutcome {
    let mut sim = SimWorld::new(s, &SimParams::default()).unwrap();
    let start: Vec<_> = s.objects.iter().map(|o| o.pose.iso()).collect();
    // The clutter's reference is where it stood; the dropped object's is the plan.
    sim.wait(seconds);
    judge_place(&sim, s, 0, planned, &start, &start, &Thresholds::default())
}

#[test]
fn clutter_the_pick_moved_fails_the_step_and_the_reason_says_the_pick_did_it() {
    // The box released where it is to go; the soup can stands 12 cm away.
    // The judge is told the can stood 5 cm to one side of that before the
    // motion: where it still stood there after the grasp phase, the place
    // moved it; where it was already here, the pick did.
    let on_table = Isometry3::translation(0.5, 0.35, 0.0);
    let can = Isometry3::translation(0.62, 0.35, 0.0);
    let s = scene(vec![("target", "place", "sugar_box", on_table), ("can", "place", "soup_can", can)]);
    let mut sim = SimWorld::new(&s, &SimParams::default()).unwrap();
    sim.wait(1.0);
    let th = Thresholds::default();
    let before = vec![on_table, Isometry3::translation(0.62, 0.40, 0.0)];
    let by_place = judge_place(&sim, &s, 0, &on_table, &before, &before, &th);
    assert!(!by_place.success);
    assert!(by_place.reason.starts_with("clutter object \"can\" moved 0.05"), "{}", by_place.reason);
    assert!(!by_place.reason.contains("pick"), "{}", by_place.reason);
    let c = &by_place.clutter[0];
    assert!((c.shift - 0.05).abs() < 2e-3 && c.pick_shift == 0.0, "{c:?}");
    let picked = vec![on_table, sim.object_pose(1)];
    let by_pick = judge_place(&sim, &s, 0, &on_table, &before, &picked, &th);
    assert!(!by_pick.success);
    assert!(by_pick.reason.ends_with(", by the pick"), "{}", by_pick.reason);
    let c = &by_pick.clutter[0];
    assert!((c.pick_shift - c.shift).abs() < 1e-12, "{c:?}");
    // The same can where it stood all along: no failure at all.
    let stood = vec![on_table, can];
    let fine = judge_place(&sim, &s, 0, &on_table, &stood, &stood, &th);
    assert!(fine.success, "{fine:?}");
}

#[test]
fn released_two_centimetres_above_the_table_it_settles_upright_and_counts() {
    let on_table = Isometry3::translation(0.5, 0.35, 0.0);
    let s = scene(vec![
        ("target", "place", "sugar_box", Translation3::new(0.0, 0.0, 0.02) * on_table),
        ("clutter", "place", "soup_can", Isometry3::translation(0.62, 0.45, 0.0)),
    ]);
    let out = settle_and_judge(&s, &on_table, 2.0);
    assert!(out.success, "{out:?}");
    assert!(out.position_error < 0.01 && out.tilt_deg < 2.0, "{out:?}");
}

#[test]
fn released_overlapping_another_object_it_fails() {
    // A coffee can released where a soup can stands: the solver pushes
    // them apart, and the placement is judged by where they end up.
    let at = Isometry3::translation(0.5, 0.35, 0.0);
    let s = scene(vec![
        ("target", "place", "coffee_can", at),
        ("clutter", "place", "soup_can", Isometry3::translation(0.505, 0.35, 0.0)),
    ]);
    let out = settle_and_judge(&s, &at, 2.0);
    assert!(!out.success, "{out:?}");
    // They separated: together they moved by more than the overlap's half.
    assert!(out.position_error + out.clutter[0].shift > 0.06, "{out:?}");
}

#[test]
fn lying_on_its_side_when_upright_was_asked_it_fails() {
    let upright = Isometry3::translation(0.5, 0.35, 0.0);
    // The sugar box on its 0.089 × 0.175 face, half its 0.038 m thickness up.
    let side = Isometry3::from_parts(
        Translation3::new(0.5, 0.35 + 0.0, 0.019),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
    ) * Translation3::new(0.0, 0.0, -0.0875);
    let s = scene(vec![("target", "place", "sugar_box", side)]);
    let out = settle_and_judge(&s, &upright, 1.0);
    assert!(!out.success && out.tilt_deg > 80.0, "{out:?}");
}

fn pick_and_place_scene() -> Scene {
    scene(vec![
        ("target", "pick", "sugar_box", Isometry3::translation(0.5, -0.4, 0.0)),
        ("bottle", "place", "mustard_bottle", Isometry3::translation(0.62, 0.48, 0.0)),
    ])
}

fn plan(via: Vec<Waypoint>) -> ExecPlan {
    let hand = HandModel::bundled().unwrap();
    let reach = HandReach::of(&hand);
    let box_top = 0.175;
    let grasp = top_grasp(&reach, [0.5, -0.4], box_top, 0.0, 0.08, 0.0);
    // Put it down 1 cm above the place table, 15 cm from the bottle.
    let place = top_grasp(&reach, [0.45, 0.30], box_top + 0.01, 0.0, 0.08, 0.0);
    ExecPlan {
        object: "target".into(),
        preshape: 0.0,
        grasp: Waypoint::Palm { palm: grasp.palm },
        place: Waypoint::Palm { palm: place.palm },
        transfer: via,
        object_pose: None,
        to_pregrasp: vec![],
        descent_allowance: None,
    }
}

/// Executes `p` in `s` with the bundled hand and arm and the default settings.
/// Executes the default plan with its grasp at `grasp` and the thresholds
/// `th`: the palm where the grasp phase ended (where the approach stopped
/// if the grasp failed there, else after the lift, which is straight up),
/// and the grasp's outcome.
fn grasp_at(
    s: &Scene,
    hand: &HandModel,
    arm: &ArmModel,
    grasp: &Grasp,
    th: &Thresholds,
) -> (Isometry3<f64>, GraspOutcome) {
    let mut p = plan(vec![]);
    p.grasp = Waypoint::Palm { palm: grasp.palm };
    let out = execute(s, &p, hand, arm, &SimParams::default(), th).unwrap();
    (out.phases.iter().find(|ph| ph.phase == "grasp").unwrap().palm.iso(), out.grasp)
}

fn run(s: &Scene, p: &ExecPlan) -> jpp_sim::exec::ExecOutcome {
    let (hand, arm) = (HandModel::bundled().unwrap(), ArmModel::bundled().unwrap());
    execute(s, p, &hand, &arm, &SimParams::default(), &Thresholds::default()).unwrap()
}

#[test]
fn a_clear_pick_and_place_succeeds_with_the_arm_collision_free() {
    let s = pick_and_place_scene();
    let out = run(&s, &plan(vec![]));
    assert!(out.grasp.success, "{:?}", out.grasp);
    let place = out.place.as_ref().unwrap();
    assert!(place.success, "{place:?} {:?}", out.phases);
    assert_eq!(out.arm.unreachable, 0, "{:?}", out.arm);
    assert!(out.arm.collisions.is_empty(), "{:?}", out.arm);
    assert!(out.arm.checks > 20);
    assert!(out.success);
}

#[test]
fn knocking_a_clutter_object_over_fails() {
    let s = pick_and_place_scene();
    // Carry the box through the bottle at table height before placing.
    let through = |x: f64, y: f64| {
        let mut p = plan(vec![]).place;
        if let Waypoint::Palm { palm } = &mut p {
            palm.position = [x, y, 0.16];
        }
        p
    };
    let via = vec![through(0.62, 0.62), through(0.62, 0.36)];
    let out = run(&s, &plan(via));
    assert!(out.grasp.success, "{:?}", out.grasp);
    let place = out.place.unwrap();
    assert!(!place.success, "{place:?}");
    let bottle = place.clutter.iter().find(|c| c.id == "bottle").unwrap();
    assert!(bottle.tilt_deg > 15.0 || bottle.shift > 0.03, "{place:?}");
    // The transfer knocked it, not the pick on the other table.
    assert!(bottle.pick_shift < 1e-3 && bottle.pick_tilt_deg < 0.5, "{bottle:?}");
    assert!(!place.reason.contains("pick"), "{place:?}");
    assert!(!out.success);
}

#[test]
fn an_object_stripped_from_the_hand_on_the_transfer_is_reported_as_fallen() {
    let s = pick_and_place_scene();
    // Down into the gap between the tables, then sideways into the place
    // table's edge, 6 cm below its top: the table does not give, so the
    // fingers lose the box, and the palm goes on.
    let at = |x: f64, y: f64, z: f64| {
        let mut p = plan(vec![]).place;
        if let Waypoint::Palm { palm } = &mut p {
            palm.position = [x, y, z];
        }
        p
    };
    let palm_z = match &plan(vec![]).place {
        Waypoint::Palm { palm } => palm.position[2],
        Waypoint::Joints { .. } => unreachable!(),
    };
    let via = vec![at(0.45, 0.0, palm_z - 0.06), at(0.45, 0.25, palm_z - 0.06), at(0.45, 0.3, palm_z + 0.1)];
    // The hand aimed at the grasp pose itself: the shallow fingertip grip
    // the edge strips (aimed 3 cm past, the grip is deeper and the box
    // stays in the hand).
    let (hand, arm) = (HandModel::bundled().unwrap(), ArmModel::bundled().unwrap());
    let th = Thresholds { approach_overshoot: 0.0, ..Thresholds::default() };
    let out = execute(&s, &plan(via), &hand, &arm, &SimParams::default(), &th).unwrap();
    assert!(out.grasp.success, "{:?}", out.grasp);
    let place = out.place.unwrap();
    assert!(!place.success);
    assert_eq!(place.reason, "the object fell out of the hand on the transfer", "{:?}", out.phases);
}

#[test]
fn unknown_objects_bad_joint_vectors_and_bad_thresholds_are_errors() {
    let s = pick_and_place_scene();
    let hand = HandModel::bundled().unwrap();
    let arm = ArmModel::bundled().unwrap();
    let mut p = plan(vec![]);
    p.object = "nothing".into();
    let e = execute(&s, &p, &hand, &arm, &SimParams::default(), &Thresholds::default()).unwrap_err();
    assert!(e.to_string().contains("not in the scene"), "{e}");
    for bad in [-0.01, f64::NAN] {
        let p = ExecPlan { descent_allowance: Some(bad), ..plan(vec![]) };
        let e = execute(&s, &p, &hand, &arm, &SimParams::default(), &Thresholds::default()).unwrap_err();
        assert!(e.to_string().contains("descent_allowance"), "{e}");
    }
    let mut p = plan(vec![]);
    p.grasp = Waypoint::Joints { q: vec![0.0; 6] };
    let e = execute(&s, &p, &hand, &arm, &SimParams::default(), &Thresholds::default()).unwrap_err();
    assert!(e.to_string().contains("6 joint values"), "{e}");
    p.grasp = Waypoint::Joints { q: vec![0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0] };
    let e = execute(&s, &p, &hand, &arm, &SimParams::default(), &Thresholds::default()).unwrap_err();
    assert!(e.to_string().contains("outside"), "{e}");
    // A palm a kilometre away: driven to for an hour of simulated time
    // before; now refused.
    let mut p = plan(vec![]);
    p.place = Waypoint::Palm { palm: Pose::at(1e3, 0.0, 0.3) };
    let e = execute(&s, &p, &hand, &arm, &SimParams::default(), &Thresholds::default()).unwrap_err();
    assert!(e.to_string().contains("from the robot's base"), "{e}");
    // A negative noise of the in-hand look is refused before anything moves.
    let th = Thresholds { in_hand_correction: 0.05, in_hand_noise: [-0.001, 0.02], ..Thresholds::default() };
    let e = execute(&s, &plan(vec![]), &hand, &arm, &SimParams::default(), &th).unwrap_err();
    assert!(e.to_string().contains("in_hand_noise[0]"), "{e}");
}

#[test]
fn a_neighbour_brushed_on_the_way_down_does_not_stop_the_descent() {
    // The box is put down flush against the side of a taller block (the
    // packing the planner asks for): the guarded descent must go on past
    // that side contact down to the table, as a force sensor that feels
    // the table's push, not the neighbour's rub, would.
    let s = scene(vec![
        ("target", "pick", "sugar_box", Isometry3::translation(0.5, -0.4, 0.0)),
        // Its −y face at y = 0.3445, where the box's +y face will be.
        ("block", "place", "wood_block", Isometry3::translation(0.45, 0.30 + 0.0445 + 0.0425, 0.0)),
    ]);
    let out = run(&s, &plan(vec![]));
    assert!(out.grasp.success, "{:?}", out.grasp);
    let at = |phase: &str| out.phases.iter().find(|p| p.phase == phase).unwrap().clone();
    // The descent went the whole 10 cm (it stops 1 cm above the table,
    // where the plan puts the box, or on touching the table).
    let (top, bottom) = (at("transfer").object.position[2], at("descend").object.position[2]);
    assert!(top - bottom > 0.085, "descended only {:.3} m: {:?}", top - bottom, out.phases);
    let place = out.place.as_ref().unwrap();
    assert!(place.success, "{place:?}");
}

#[test]
fn setting_down_on_top_of_a_block_stops_the_descent_there() {
    // A place planned 5 cm into a block's top: the descent stops where the
    // box sets down on the block (a contact under it), 5 cm short.
    let s = scene(vec![
        ("target", "pick", "sugar_box", Isometry3::translation(0.5, -0.4, 0.0)),
        ("block", "place", "wood_block", Isometry3::translation(0.45, 0.30, 0.0)),
    ]);
    let mut p = plan(vec![]);
    let reach = HandReach::of(&HandModel::bundled().unwrap());
    let block_top = 0.2;
    p.place = Waypoint::Palm { palm: top_grasp(&reach, [0.45, 0.30], 0.175 + block_top - 0.05, 0.0, 0.08, 0.0).palm };
    let out = run(&s, &p);
    assert!(out.grasp.success, "{:?}", out.grasp);
    let at = |phase: &str| out.phases.iter().find(|p| p.phase == phase).unwrap().clone();
    let bottom = at("descend").object.position[2];
    assert!((bottom - block_top).abs() < 0.01, "stopped with the box's base at {bottom:.3} m: {:?}", out.phases);
    assert!(out.place.as_ref().unwrap().resting, "{:?}", out.place);
    // Stopped 5 cm short, the hand retreats its 10 cm from there (the arm
    // reaches that far here), clear of the box.
    let (stop, end) = (at("descend").palm.position[2], at("retreat").palm.position[2]);
    let d = Thresholds::default().retreat_distance;
    assert!((end - stop - d).abs() < 0.005, "retreated from {stop:.3} m to {end:.3} m");
}

#[test]
fn the_executed_approach_aims_past_the_grasp_pose_and_stops_where_the_hand_pushes() {
    let s = pick_and_place_scene();
    let (hand, arm) = (HandModel::bundled().unwrap(), ArmModel::bundled().unwrap());
    let reach = HandReach::of(&hand);
    // The palm's height where the approach ended (the grasp failed there,
    // fingers on air) or after the lift (it held: the same lift for both).
    let ended = |depth: f64, overshoot: f64| {
        let g = top_grasp(&reach, [0.5, -0.4], 0.175, 0.0, depth, 0.0);
        let th = Thresholds { approach_overshoot: overshoot, ..Thresholds::default() };
        let (palm, outcome) = grasp_at(&s, &hand, &arm, &g, &th);
        (palm.translation.z, outcome)
    };
    // Fingertips 3 cm above the box's top: nothing is in the way, so the
    // hand goes the whole 3 cm further, and the fingers still find nothing.
    let ((z0, g0), (z3, g3)) = (ended(-0.03, 0.0), ended(-0.03, 0.03));
    assert!(!g0.success && !g3.success, "{g0:?} {g3:?}");
    assert!((z0 - z3 - 0.03).abs() < 0.003, "went {:.4} m further, not 0.03", z0 - z3);
    // The palm face 1 cm above the top: it touches the box after about
    // 1 cm and stops there, well short of the 3 cm it aimed past.
    let depth = reach.fingertips - reach.palm_face - 0.01;
    let ((z0, g0), (z3, g3)) = (ended(depth, 0.0), ended(depth, 0.03));
    assert_eq!(g0.success, g3.success, "{g0:?} {g3:?}");
    let further = z0 - z3;
    assert!(further > 0.003 && further < 0.02, "went {further:.4} m further");
    // A fingertip coming down on the box's top face (the grasp 3 cm off
    // its centre, across the box's 3.8 cm) pushes the box into the table:
    // the force-guarded approach (the default) stops there, as one that
    // stops at the first touch does, 2 cm into the 13 cm it would go.
    let stop = |force: f64| {
        let g = top_grasp(&reach, [0.53, -0.4], 0.175, 0.0, 0.08, 0.0);
        let th = Thresholds { approach_stop_force: force, ..Thresholds::default() };
        let (palm, outcome) = grasp_at(&s, &hand, &arm, &g, &th);
        assert!(!outcome.success, "{outcome:?}");
        palm.translation.z
    };
    let (touch, pushed) = (stop(0.0), stop(Thresholds::default().approach_stop_force));
    let pregrasp = 0.175 - 0.08 + reach.fingertips + 0.10;
    assert!(pregrasp - touch < 0.03, "the first touch stopped it {:.3} m in", pregrasp - touch);
    assert!((touch - pushed).abs() < 0.005, "stopped at {pushed:.3} m, the first touch at {touch:.3} m");
}

#[test]
fn the_approach_stops_its_overshoot_short_of_the_table_under_a_low_object() {
    // The `stack` suite's second block: 6.7 × 13 cm and 6.1 cm tall. A top
    // grasp across its 6.7 cm with the open fingertips 1 cm above the pick
    // table. Aimed the full 3 cm past it, the approach pressed the
    // fingertips into the table, and they could not close (the benchmark's
    // every grasp of it did so). The overshoot stops short instead, with
    // the fingertips `approach_table_clearance` above the table, and the
    // fingers close on the box.
    let low = standard_library().into_iter().find(|o| o.name == "proc_box_2026_126").unwrap();
    let top = low.height();
    let mut s = pick_and_place_scene();
    s.objects[0].object = low;
    let (hand, arm) = (HandModel::bundled().unwrap(), ArmModel::bundled().unwrap());
    let reach = HandReach::of(&hand);
    let g = top_grasp(&reach, [0.5, -0.4], top, 0.0, top - 0.01, 0.0);
    let th = Thresholds::default();
    let (palm, outcome) = grasp_at(&s, &hand, &arm, &g, &th);
    assert!(outcome.success, "{outcome:?}");
    // The grasp phase ends after the lift, straight up by `lift_height`.
    let tips = palm.translation.z - th.lift_height - reach.fingertips;
    assert!(
        (tips - th.approach_table_clearance).abs() < 0.002,
        "the fingertips stopped {tips:.4} m above the table, not {}",
        th.approach_table_clearance
    );
}

#[test]
fn a_descent_not_down_by_the_place_pose_goes_on_until_the_object_sets_down() {
    // The box is planned to be let go `above` metres over the place table
    // (the hand holds it higher than the plan thinks, say). The guarded
    // descent goes on past the place pose, at most `descent_overshoot`,
    // and stops where the box sets down; no farther than the plan's
    // descent allowance, where it gives one.
    let s = pick_and_place_scene();
    let (hand, arm) = (HandModel::bundled().unwrap(), ArmModel::bundled().unwrap());
    let reach = HandReach::of(&hand);
    let base_at = |above: f64, overshoot: f64, allowance: Option<f64>| {
        let mut p = plan(vec![]);
        p.place = Waypoint::Palm { palm: top_grasp(&reach, [0.45, 0.30], 0.175 + above, 0.0, 0.08, 0.0).palm };
        p.descent_allowance = allowance;
        let th = Thresholds { approach_overshoot: 0.0, descent_overshoot: overshoot, ..Thresholds::default() };
        let out = execute(&s, &p, &hand, &arm, &SimParams::default(), &th).unwrap();
        assert!(out.grasp.success, "{:?}", out.grasp);
        let at = |phase: &str| out.phases.iter().find(|ph| ph.phase == phase).unwrap();
        // Below the place pose or at it, the retreat is the whole 10 cm
        // from where the descent stopped.
        let (stop, end) = (at("descend").palm.position[2], at("retreat").palm.position[2]);
        let planned = top_grasp(&reach, [0.45, 0.30], 0.175 + above, 0.0, 0.08, 0.0).palm.position[2];
        if stop <= planned + 1e-3 {
            assert!((end - stop - th.retreat_distance).abs() < 0.005, "retreated from {stop:.3} m to {end:.3} m");
        }
        at("descend").object.position[2]
    };
    let base_at_descent = |above: f64, overshoot: f64| base_at(above, overshoot, None);
    // Stopping at the place pose, the box is let go 3 cm up.
    let z = base_at_descent(0.03, 0.0);
    assert!((z - 0.03).abs() < 0.006, "the box's base was at {z:.3} m");
    // Going on, it is let go on the table.
    let z = base_at_descent(0.03, 0.05);
    assert!(z.abs() < 0.006, "the box's base was at {z:.3} m");
    // No further than the overshoot: 8 cm up, it stops 3 cm up.
    let z = base_at_descent(0.08, 0.05);
    assert!((z - 0.03).abs() < 0.006, "the box's base was at {z:.3} m");
    // The plan checked 1 cm of the way down: 2 cm up. With 5 cm checked,
    // as far as the overshoot goes, it is let go on the table.
    let z = base_at(0.03, 0.05, Some(0.01));
    assert!((z - 0.02).abs() < 0.006, "the box's base was at {z:.3} m");
    let z = base_at(0.03, 0.05, Some(0.08));
    assert!(z.abs() < 0.006, "the box's base was at {z:.3} m");
}

#[test]
fn the_force_guarded_approach_pushes_on_past_the_first_touch_until_the_push_builds() {
    // A side grasp aimed 4 cm into the sugar box (0.51 kg, µ 0.8: it slides
    // on the table under about 4 N). Stopped at the first touch, the palm
    // stays where it met the box. Force-guarded (10 N, the default), it
    // pushes on while the box gives way, and stops once the push, which
    // must also speed the box up to the palm's, builds past 10 N: well
    // short of the 4 cm an unguarded move would go.
    let s = pick_and_place_scene();
    let (hand, arm) = (HandModel::bundled().unwrap(), ArmModel::bundled().unwrap());
    let reach = HandReach::of(&hand);
    let palm_x = |force: f64| {
        // From −x: the palm face 2.1 cm past the box's axis, at mid-height.
        let g = side_grasp(&reach, [0.5, -0.4], 0.09, std::f64::consts::PI, -0.021, 0.0);
        let th = Thresholds { approach_stop_force: force, approach_overshoot: 0.0, ..Thresholds::default() };
        let (palm, outcome) = grasp_at(&s, &hand, &arm, &g, &th);
        assert!(outcome.success, "{outcome:?}");
        palm.translation.x
    };
    let further = palm_x(Thresholds::default().approach_stop_force) - palm_x(0.0);
    assert!(further > 0.003 && further < 0.03, "went {further:.4} m past the first touch");
}

/// The tilt (rad) past which an upright cylinder-based object tips over:
/// where its centre of mass passes over the rim of its base, atan(r / z).
fn tipping_angle(o: &ObjectSpec) -> f64 {
    let (mut v, mut vz) = (0.0, 0.0);
    for p in &o.parts {
        v += p.shape.volume();
        vz += p.shape.volume() * p.pose.iso().translation.z;
    }
    let Primitive::Cylinder { radius, .. } = o.parts[0].shape else { panic!("{}: base is not a cylinder", o.name) };
    (radius / (vz / v)).atan()
}

/// Tilt (degrees) of object `name`'s z axis and its speed after
/// `seconds`, let go at rest on the place table tilted `tilt` (rad) about
/// the horizontal axis at `azimuth` (rad) from x, its base's rim on the
/// table.
fn let_go_tilted(name: &str, azimuth: f64, tilt: f64, seconds: f64) -> (f64, f64) {
    let Primitive::Cylinder { radius, .. } = obj(name).parts[0].shape else { panic!("{name}: base is not a cylinder") };
    let axis = nalgebra::Unit::new_normalize(Vector3::new(azimuth.cos(), azimuth.sin(), 0.0));
    let x = Isometry3::from_parts(
        Translation3::new(0.5, 0.35, radius * tilt.sin() + 0.0005),
        UnitQuaternion::from_axis_angle(&axis, tilt),
    );
    let mut sim = SimWorld::new(&scene(vec![("target", "place", name, x)]), &SimParams::default()).unwrap();
    sim.wait(seconds);
    let z = sim.object_pose(0).rotation * Vector3::z();
    (z.z.clamp(-1.0, 1.0).acos().to_degrees(), sim.object_speed(0))
}

#[test]
fn a_standing_cylinder_let_go_short_of_its_tipping_angle_rights_itself_and_past_it_falls() {
    // Before the cap squares, rapier's cylinder rocked harder and harder
    // from 10° (the bottle) and 5° (the chips can) until it fell over.
    // Tilted about x, the low side is at a corner of the cap squares;
    // about an axis turned half a corner spacing, midway between two.
    let midway = std::f64::consts::PI / (4 * jpp_sim::object::CAP_SQUARES) as f64;
    for name in ["bottle", "chips_can", "coffee_can"] {
        let tip = tipping_angle(&obj(name));
        for azimuth in [0.0, midway] {
            for f in [0.3, 0.45, 0.6] {
                let (tilt, speed) = let_go_tilted(name, azimuth, f * tip, 5.0);
                assert!(
                    tilt < 1.0 && speed < 0.005,
                    "{name} let go at {:.1}° about {:.2} rad: {tilt:.1}° at {speed:.3} m/s",
                    (f * tip).to_degrees(),
                    azimuth
                );
            }
            let (tilt, _) = let_go_tilted(name, azimuth, tip + 4f64.to_radians(), 3.0);
            assert!(tilt > 60.0, "{name} let go 4° past its tipping angle stands at {tilt:.1}°");
        }
    }
}

#[test]
fn a_simulated_cylinder_lies_within_the_true_one_and_stands_on_its_base() {
    // The bottle: a body standing on the table and a neck on top of it.
    let o = obj("bottle");
    let Primitive::Cylinder { radius, .. } = o.parts[0].shape else { panic!("bottle base is not a cylinder") };
    let shapes = o.sim_shapes();
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for s in &shapes {
        let a = s.shape.compute_aabb(&jpp_sim::pose::to_rapier(&s.pose));
        for k in 0..3 {
            lo[k] = lo[k].min(a.mins[k] as f64);
            hi[k] = hi[k].max(a.maxs[k] as f64);
        }
    }
    // As far as the true object reaches, no further: the base and the
    // top are flush.
    let (tlo, thi) = o.local_aabb();
    for k in 0..3 {
        assert!((lo[k] - tlo[k]).abs() < 1e-6 && (hi[k] - thi[k]).abs() < 1e-6, "{lo:?} {hi:?} against {tlo} {thi}");
    }
    // Only the body's base gets squares: the neck is parry's cylinder.
    let squares: Vec<_> = shapes.iter().filter(|s| s.tables_only).collect();
    assert_eq!(squares.len(), jpp_sim::object::CAP_SQUARES);
    assert_eq!(shapes.len(), 2 + squares.len());
    // Every corner of a square's underside lies on the base's rim, at the
    // table; together they span the rim evenly.
    let mut azimuths = vec![];
    for s in &squares {
        let h = s.shape.as_cuboid().unwrap().half_extents;
        for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
            let c = s.pose * nalgebra::Point3::new(sx * h.x as f64, sy * h.y as f64, -h.z as f64);
            let r = (c.x * c.x + c.y * c.y).sqrt();
            assert!((r - radius).abs() < 1e-6 && c.z.abs() < 1e-6, "corner at r {r}, z {} of a {radius} cylinder", c.z);
            azimuths.push(c.y.atan2(c.x).rem_euclid(std::f64::consts::TAU));
        }
    }
    azimuths.sort_by(f64::total_cmp);
    let n = 4 * jpp_sim::object::CAP_SQUARES;
    assert_eq!(azimuths.len(), n, "{azimuths:?}");
    for w in azimuths.windows(2) {
        assert!((w[1] - w[0] - std::f64::consts::TAU / n as f64).abs() < 1e-6, "{azimuths:?}");
    }
    // The mass goes by the true parts' volumes.
    let v: f64 = shapes.iter().map(|s| s.volume).sum();
    assert!((v - o.volume()).abs() < 1e-12);
}

/// The default plan, executed with the in-hand correction set to
/// `correction`, where the plan has the object set down 3 cm along +y
/// from where its place palm puts the box as the hand holds it (as a plan
/// would that believed the box sat 3 cm to one side in the hand): the
/// place outcome and the box's horizontal distance from that planned pose
/// just before the fingers opened.
fn believed_aside(correction: f64) -> (jpp_sim::exec::PlaceOutcome, f64) {
    let s = pick_and_place_scene();
    let mut p = plan(vec![]);
    let (g, x) = match (&p.grasp, &p.place) {
        (Waypoint::Palm { palm: g }, Waypoint::Palm { palm: x }) => (g.iso(), x.iso()),
        _ => unreachable!(),
    };
    let planned = Translation3::new(0.0, 0.03, 0.0) * x * g.inverse() * s.objects[0].pose.iso();
    p.object_pose = Some(Pose::from_iso(&planned));
    let th = Thresholds { in_hand_correction: correction, ..Thresholds::default() };
    let hand = HandModel::bundled().unwrap();
    let out = execute(&s, &p, &hand, &ArmModel::bundled().unwrap(), &SimParams::default(), &th).unwrap();
    assert!(out.grasp.success, "{:?}", out.grasp);
    let before_open = out.phases.iter().find(|ph| ph.phase == "descend").unwrap().object.iso();
    // Horizontal: the guarded descent, not the correction, sets the height.
    let d = before_open.translation.vector - planned.translation.vector;
    (out.place.unwrap(), d.xy().norm())
}

#[test]
fn looking_at_the_object_in_the_hand_puts_it_where_the_plan_has_it() {
    let (plain, plain_error) = believed_aside(0.0);
    // (Closing the fingers moves the box in the hand too, so it is set down
    // nearer 4 cm than 3 from that pose without the look.)
    assert!(plain_error > 0.025, "{plain_error} m {plain:?}");
    // The look errs by 3 mm per axis (σ); the correction takes out the rest.
    let (looked, looked_error) = believed_aside(0.05);
    assert!(looked.success, "{looked:?}");
    assert!(looked_error < 0.01, "{looked_error} m against {plain_error} m without the look");
    assert!(looked.position_error < 0.015, "{looked:?}");
    // A correction larger than allowed is not made: as without the look.
    let (capped, capped_error) = believed_aside(0.01);
    assert_eq!(capped_error, plain_error, "{capped:?}");
}

#[test]
fn a_transfer_that_drives_the_palm_into_the_table_is_a_collision() {
    // The clear plan with a via point halfway, its palm 3 cm into the place
    // table (the held box first): a real palm would hit the table there.
    let s = pick_and_place_scene();
    let clear = plan(vec![]);
    let Waypoint::Palm { palm: place } = clear.place else { unreachable!() };
    // The palm points down at the place; the bundled palm is a cylinder
    // from 0 to 7.5 cm along the approach, so with its frame 4.5 cm up its
    // end is 3 cm into the table top (at z 0).
    let mut low = place.iso();
    low.translation.vector += Vector3::new(0.02, 0.0, 0.045 - low.translation.z);
    let out = run(&s, &plan(vec![Waypoint::Palm { palm: Pose::from_iso(&low) }]));
    assert!(!out.success);
    assert!(out.arm.collisions.contains(&("palm".to_string(), "place".to_string())), "{:?}", out.arm);
    assert!(out.arm.palm_in_table > jpp_sim::exec::PALM_TABLE_DEPTH, "{:?}", out.arm);
    // The clear plan: the palm never nears a table.
    assert_eq!(run(&s, &clear).arm.palm_in_table, 0.0);
}

/// The arm's configuration (IK from home) with the palm `dz` above `plan`'s
/// grasp pose.
fn palm_above_the_grasp(s: &Scene, arm: &ArmModel, plan: &ExecPlan, dz: f64) -> Vec<f64> {
    let Waypoint::Palm { palm } = &plan.grasp else { unreachable!() };
    let mut x = palm.iso();
    x.translation.vector.z += dz;
    arm.ik(&(s.robot_base.iso().inverse() * x), &arm.home).unwrap()
}

#[test]
fn a_way_to_the_pregrasp_through_the_object_is_a_collision() {
    // The arm's configuration with the palm 15 cm lower than the clear
    // plan's top grasp of the box: its wrist is down in the box. On the
    // way to the pre-grasp (checked without physics) that is a collision
    // with the object still to be picked; the way from home to the clear
    // plan's grasp configuration is not.
    let s = pick_and_place_scene();
    let arm = ArmModel::bundled().unwrap();
    let clear = plan(vec![]);
    let at = |dz: f64| palm_above_the_grasp(&s, &arm, &clear, dz);
    let through = ExecPlan { to_pregrasp: vec![arm.home.clone(), at(-0.15), at(0.1)], ..clear.clone() };
    let out = run(&s, &through);
    assert!(!out.success);
    assert!(out.arm.collisions.iter().any(|(_, what)| what == "target"), "{:?}", out.arm);
    let around = ExecPlan { to_pregrasp: vec![arm.home.clone(), at(0.1)], ..clear.clone() };
    let out = run(&s, &around);
    assert!(out.success && out.arm.collisions.is_empty(), "{:?}", out.arm);
    // Joint vectors of the wrong length are refused before anything moves.
    let short = ExecPlan { to_pregrasp: vec![vec![0.0; 6]], ..clear.clone() };
    let hand = HandModel::bundled().unwrap();
    let e = execute(&s, &short, &hand, &arm, &SimParams::default(), &Thresholds::default()).unwrap_err();
    assert!(e.to_string().contains("to_pregrasp position: 6 joint values"), "{e}");
}

#[test]
fn an_open_hand_through_the_object_on_the_way_to_the_pregrasp_is_a_collision() {
    // The palm 4 cm lower than the clear plan's top grasp of the box, on
    // the way to the pre-grasp: the arm stays above the box, the open hand
    // is down in it. The physics starts at the pre-grasp, so only the
    // kinematic check of the open hand sees this.
    let s = pick_and_place_scene();
    let arm = ArmModel::bundled().unwrap();
    let clear = plan(vec![]);
    let at = |dz: f64| palm_above_the_grasp(&s, &arm, &clear, dz);
    let through = ExecPlan { to_pregrasp: vec![arm.home.clone(), at(-0.04), at(0.1)], ..clear };
    let out = run(&s, &through);
    assert!(!out.success);
    let hit: Vec<_> = out.arm.collisions.iter().filter(|(_, what)| what == "target").map(|(who, _)| who).collect();
    assert!(hit.contains(&&"palm".to_string()), "{:?}", out.arm);
    assert!(hit.iter().all(|who| who == &"palm" || who.starts_with("finger_")), "the arm touched it: {:?}", out.arm);
    // (Without the dip the path is clear: the test above.)
}

#[test]
fn the_open_hands_shapes_touch_what_the_simulated_hand_touches() {
    // HandModel::open_shapes (the kinematic check) against the hand the
    // physics builds (SimWorld::add_hand, its own colliders from the
    // URDF): put at palm poses over and beside the box, with two
    // preshapes, the two agree on whether the hand touches it. Poses
    // within 2 mm of touching are left out (the physics counts contacts a
    // little before they close).
    use jpp_sim::solid::{Solid, distance, touching};
    let s = pick_and_place_scene();
    let hand = HandModel::bundled().unwrap();
    let reach = HandReach::of(&hand);
    let target = &s.objects[0];
    let box_shapes: Vec<_> = target
        .object
        .shapes()
        .into_iter()
        .map(|(sh, x)| (Solid::of(sh.as_ref()).unwrap(), target.pose.iso() * x))
        .collect();
    let [lo, hi] = hand.preshape_limits;
    let (mut n_touching, mut n_clear) = (0, 0);
    for preshape in [lo, 0.5 * (lo + hi)] {
        let shapes = hand.open_shapes(preshape).unwrap();
        for dz in [-0.08, -0.05, -0.03, -0.01, 0.0, 0.02, 0.05] {
            for dx in [-0.06, -0.03, 0.0, 0.04] {
                let g = top_grasp(&reach, [0.5 + dx, -0.4], 0.175 + dz, 0.3, 0.08, preshape);
                let palm = g.palm.iso();
                let gap = shapes
                    .iter()
                    .flat_map(|(_, (sh, x))| box_shapes.iter().map(move |(b, xb)| distance(sh, &(palm * x), b, xb)))
                    .fold(f64::INFINITY, f64::min);
                let kinematic =
                    shapes.iter().any(|(_, (sh, x))| box_shapes.iter().any(|(b, xb)| touching(sh, &(palm * x), b, xb)));
                if gap > 0.0 && gap < 0.002 {
                    continue;
                }
                let mut sim = SimWorld::new(&s, &SimParams::default()).unwrap();
                sim.add_hand(&hand, &palm, preshape).unwrap();
                sim.step();
                assert_eq!(
                    sim.hand_touches(0),
                    kinematic,
                    "preshape {preshape}, dz {dz}, dx {dx}: gap {gap:.4} m, the shapes say {kinematic}"
                );
                if kinematic { n_touching += 1 } else { n_clear += 1 }
            }
        }
    }
    // Both verdicts were put to the test.
    assert!(n_touching >= 5 && n_clear >= 5, "{n_touching} touching, {n_clear} clear");
}
