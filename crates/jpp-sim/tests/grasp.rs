//! Grasp outcomes in jpp-sim: the cases of the issue, physically judged.
#![allow(clippy::unwrap_used)]

use jpp_sim::exec::{LabelApproach, LabelOptions, label_grasp};
use jpp_sim::grasps::{HandReach, side_grasp, top_grasp};
use jpp_sim::hand::HandModel;
use jpp_sim::object::{ObjectSpec, ycb_like};
use jpp_sim::pose::Pose;

fn cracker() -> ObjectSpec {
    ycb_like().into_iter().find(|o| o.name == "cracker_box").unwrap()
}

fn setup() -> (HandModel, HandReach, LabelOptions) {
    let hand = HandModel::bundled().unwrap();
    let reach = HandReach::of(&hand);
    (hand, reach, LabelOptions::default())
}

#[test]
fn hand_reach_matches_the_urdf() {
    let (_, reach, _) = setup();
    // Palm face at 0.075 m; proximal 0.056 m + distal box 0.045 m.
    assert!((reach.palm_face - 0.075).abs() < 1e-9, "{reach:?}");
    assert!((reach.fingertips - 0.176).abs() < 1e-9, "{reach:?}");
}

#[test]
fn centred_top_grasp_across_the_narrow_side_succeeds() {
    let (hand, reach, opts) = setup();
    let o = cracker();
    // The box's 0.060 m side runs along world x: pinch across x (yaw 0).
    let g = top_grasp(&reach, [0.0, 0.0], o.height(), 0.0, 0.08, 0.0);
    let out = label_grasp(&hand, &o, &Pose::default(), &g, &opts).unwrap();
    assert!(out.success, "{out:?}");
    assert!(out.rise > 0.09 && out.in_hand, "{out:?}");
}

#[test]
fn grasp_ten_centimetres_away_fails() {
    let (hand, reach, opts) = setup();
    let o = cracker();
    let g = top_grasp(&reach, [0.10, 0.0], o.height(), 0.0, 0.08, 0.0);
    let out = label_grasp(&hand, &o, &Pose::default(), &g, &opts).unwrap();
    assert!(!out.success, "{out:?}");
    assert!(out.rise.abs() < 0.01, "{out:?}");
}

#[test]
fn closing_on_empty_air_fails() {
    let (hand, reach, opts) = setup();
    let o = cracker();
    // 25 cm above the box: the fingers close on nothing.
    let g = top_grasp(&reach, [0.0, 0.0], o.height() + 0.25, 0.0, 0.08, 0.0);
    let out = label_grasp(&hand, &o, &Pose::default(), &g, &opts).unwrap();
    assert!(!out.success && !out.in_hand, "{out:?}");
}

#[test]
fn grasp_across_the_widest_side_fails() {
    let (hand, reach, opts) = setup();
    let o = cracker();
    // Across the 0.158 m side (world y), wider than the 0.082 m opening.
    let g = top_grasp(&reach, [0.0, 0.0], o.height(), std::f64::consts::FRAC_PI_2, 0.08, 0.0);
    let out = label_grasp(&hand, &o, &Pose::default(), &g, &opts).unwrap();
    assert!(!out.success, "{out:?}");
}

#[test]
fn side_grasp_of_a_can_succeeds_and_a_far_one_fails() {
    let (hand, reach, opts) = setup();
    let can = ycb_like().into_iter().find(|o| o.name == "soup_can").unwrap();
    // 7 cm up: the palm (a cylinder of 6.2 cm radius about the approach)
    // clears the table. At 5 cm it starts 1.2 cm into it, and the guarded
    // approach does not move.
    let g = side_grasp(&reach, [0.0, 0.0], 0.07, 0.0, 0.04, 0.0);
    let out = label_grasp(&hand, &can, &Pose::default(), &g, &opts).unwrap();
    assert!(out.success, "{out:?}");
    let low = side_grasp(&reach, [0.0, 0.0], 0.05, 0.0, 0.04, 0.0);
    let out = label_grasp(&hand, &can, &Pose::default(), &low, &opts).unwrap();
    assert!(!out.success, "{out:?}");
    let far = side_grasp(&reach, [0.0, 0.0], 0.07, 0.0, 0.15, 0.0);
    let out = label_grasp(&hand, &can, &Pose::default(), &far, &opts).unwrap();
    assert!(!out.success, "{out:?}");
}

/// A top grasp planned with the fingertips level with the box's top:
/// aimed at the pose itself (the default, first-touch labelling) the
/// fingers close above the box; the executor aims `approach_overshoot`
/// (3 cm) past it and stops on force, so the fingers close 3 cm down the
/// sides and hold. The shipped classifier learnt the first.
#[test]
fn the_executed_approach_goes_past_a_shallow_grasp_and_first_touch_does_not() {
    let (hand, reach, opts) = setup();
    assert_eq!(opts.approach, LabelApproach::FirstTouch, "the shipped networks' labels by default");
    let o = cracker();
    let g = top_grasp(&reach, [0.0, 0.0], o.height(), 0.0, 0.0, 0.0);
    let out = label_grasp(&hand, &o, &Pose::default(), &g, &opts).unwrap();
    assert!(!out.success && !out.in_hand, "{out:?}");
    let executed = LabelOptions { approach: LabelApproach::Executed, ..opts };
    let out = label_grasp(&hand, &o, &Pose::default(), &g, &executed).unwrap();
    assert!(out.success, "{out:?}");
}

#[test]
fn labels_are_deterministic_for_a_seed() {
    let (hand, reach, opts) = setup();
    let o = cracker();
    let g = top_grasp(&reach, [0.005, 0.01], o.height(), 0.1, 0.07, 0.0);
    let a = label_grasp(&hand, &o, &Pose::default(), &g, &opts).unwrap();
    let b = label_grasp(&hand, &o, &Pose::default(), &g, &opts).unwrap();
    assert_eq!(a, b);
    let c = label_grasp(&hand, &o, &Pose::default(), &g, &LabelOptions { seed: 9, ..opts }).unwrap();
    assert_ne!(a.rise, c.rise, "another seed draws another execution error");
}

#[test]
fn bad_grasps_are_errors_not_panics() {
    let (hand, reach, opts) = setup();
    let o = cracker();
    let mut g = top_grasp(&reach, [0.0, 0.0], o.height(), 0.0, 0.08, 0.0);
    g.palm.position[0] = f64::NAN;
    let e = label_grasp(&hand, &o, &Pose::default(), &g, &opts).unwrap_err();
    assert!(e.to_string().contains("non-finite"), "{e}");
    let g = top_grasp(&reach, [0.0, 0.0], o.height(), 0.0, 0.08, 3.0);
    let e = label_grasp(&hand, &o, &Pose::default(), &g, &opts).unwrap_err();
    assert!(e.to_string().contains("preshape"), "{e}");
    // Settings that would stall the simulation are refused up front.
    let g = top_grasp(&reach, [0.0, 0.0], o.height(), 0.0, 0.08, 0.0);
    let mut stalled = opts.clone();
    stalled.thresholds.approach_speed = 0.0;
    let e = label_grasp(&hand, &o, &Pose::default(), &g, &stalled).unwrap_err();
    assert!(e.to_string().contains("approach_speed"), "{e}");
    let mut stalled = opts;
    stalled.shake_seconds = f64::INFINITY;
    assert!(label_grasp(&hand, &o, &Pose::default(), &g, &stalled).is_err());
}

/// Slip of a grasp held still for `hold` seconds after the lift (no shake).
fn slip_after(hold: f64, friction_in_bias_pass: bool) -> f64 {
    let (hand, reach, mut opts) = setup();
    let o = cracker();
    opts.shake_seconds = 0.0;
    opts.thresholds.hold_seconds = hold;
    opts.params.friction_in_bias_pass = friction_in_bias_pass;
    let g = top_grasp(&reach, [0.0, 0.0], o.height(), 0.0, 0.08, 0.0);
    let out = label_grasp(&hand, &o, &Pose::default(), &g, &opts).unwrap();
    assert!(out.success, "{out:?}");
    out.slip
}

/// Static friction holds: a box pinched at its middle, its weight well
/// inside the friction cone, stays put in the hand. Between 1 s and 6 s of
/// holding still it may settle by a few millimetres, not creep out; with
/// rapier's default (no friction in the bias pass) it slides about 9 mm.
#[test]
fn a_held_box_does_not_creep_out_of_the_hand() {
    let creep = slip_after(6.0, true) - slip_after(1.0, true);
    assert!(creep < 0.004, "crept {creep} m in 5 s");
    let rapier_default = slip_after(6.0, false) - slip_after(1.0, false);
    assert!(rapier_default > 2.0 * creep.max(0.001), "rapier's default crept {rapier_default} m, ours {creep} m");
}

/// The contact force that the executor's guarded approach reads
/// (`SimWorld::hand_contact_force`), against Newton: a cube resting on the
/// upturned palm presses on it with its weight, and nothing touching is 0.
#[test]
fn the_hand_feels_the_weight_of_a_cube_resting_on_its_palm() {
    use jpp_sim::scene::{Scene, SceneObject, Table};
    use jpp_sim::world::{SimParams, SimWorld};
    use nalgebra::{Isometry3, UnitQuaternion, Vector3};
    let (hand, reach, _) = setup();
    let cube = ycb_like().into_iter().find(|o| o.name == "rubiks_cube").unwrap();
    // The palm faces up (its +x, the approach axis, along world +z), its
    // face at 0.3 m; the cube starts 1 mm above it, between the open fingers.
    let face = 0.3;
    let palm = Isometry3::from_parts(
        Vector3::new(0.0, 0.0, face - reach.palm_face).into(),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -std::f64::consts::FRAC_PI_2),
    );
    let scene = Scene {
        robot_base: Pose::default(),
        tables: vec![Table { name: "floor".into(), centre: [2.0, 2.0], size: [1.0, 1.0], height: 0.0, friction: 0.8 }],
        objects: vec![SceneObject {
            id: "cube".into(),
            table: "floor".into(),
            object: cube.clone(),
            pose: Pose::at(0.0, 0.0, face + 0.001),
        }],
        target: None,
    };
    let params = SimParams::default();
    let mut sim = SimWorld::new(&scene, &params).unwrap();
    sim.add_hand(&hand, &palm, 0.0).unwrap();
    sim.step();
    assert_eq!(sim.hand_contact_force(), 0.0, "nothing touches the hand yet");
    sim.wait(1.0);
    assert!(sim.hand_touches(0), "the cube rests on the palm");
    let steps = 120;
    let mut mean = 0.0;
    for _ in 0..steps {
        sim.wait(params.dt);
        mean += sim.hand_contact_force() / steps as f64;
    }
    let weight = cube.mass * 9.81;
    assert!((mean - weight).abs() < 0.1 * weight, "felt {mean:.3} N, the cube weighs {weight:.3} N");
}

/// The kinematic palm and a fixed table: rapier computes no contact
/// between them by default, so a palm driven into a table went unseen.
#[test]
fn the_palm_in_a_table_is_seen_and_measured() {
    use jpp_sim::scene::{Scene, Table};
    use jpp_sim::world::{SimParams, SimWorld};
    use nalgebra::{Isometry3, UnitQuaternion, Vector3};
    let (hand, _, _) = setup();
    let floor = Table { name: "floor".into(), centre: [0.0, 0.0], size: [1.0, 1.0], height: 0.0, friction: 0.8 };
    let scene = Scene { robot_base: Pose::default(), tables: vec![floor], objects: vec![], target: None };
    // The palm facing down (approach along −z), its frame `z` above the
    // table top. The bundled palm is a cylinder from 0 to 7.5 cm along the
    // approach (origin 0.0375, length 0.075): its end is 0.075 − z deep.
    let depth_at = |z: f64| {
        let palm = Isometry3::from_parts(
            Vector3::new(0.0, 0.0, z).into(),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2),
        );
        let mut sim = SimWorld::new(&scene, &SimParams::default()).unwrap();
        sim.add_hand(&hand, &palm, 0.0).unwrap();
        sim.step();
        sim.palm_in_a_table().map(|(table, d)| {
            assert_eq!(table, 0);
            assert!(sim.hand_touches_a_table() && sim.hand_in_contact());
            d
        })
    };
    assert_eq!(depth_at(0.2), None, "the palm 12.5 cm above the table touches it");
    for z in [0.06, 0.04] {
        let d = depth_at(z).unwrap_or_else(|| panic!("the palm {} m into the table was not seen", 0.075 - z));
        assert!((d - (0.075 - z)).abs() < 1e-3, "{d} m deep, put {} m in", 0.075 - z);
    }
}
