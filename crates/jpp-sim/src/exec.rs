//! Executing grasps and plans in the physics world, and judging them.
//!
//! Grasp (as the paper counts it): from a pre-grasp pose backed off along
//! the palm's −x, approach (a guarded move: labelling stops it at the
//! hand's first contact with anything unless told to approach as the
//! executor does, [`LabelApproach`]; an executed plan aims
//! `approach_overshoot` past the grasp and stops where the contact force
//! on the hand passes `approach_stop_force`), close the fingers,
//! lift `lift_height` and hold for `hold_seconds` (labelling adds a short
//! shake). Success: the object rose at least `min_lift_fraction` of the
//! lift, touches the hand and not the table, and slid at most `max_slip`
//! in the hand during the lift and hold.
//!
//! Place: transfer to the pre-place pose (`lift_height` above the place
//! pose), descend (guarded: it stops when the object sets down on the table
//! or another object, a contact within 45° of vertical; a neighbour it
//! brushes does not stop it; not down by the place pose, it goes on, at
//! most `descent_overshoot` and the plan's `descent_allowance`), open,
//! retreat along the palm's −x (as far as the arm reaches, at most
//! `retreat_distance`), settle for `settle_seconds`. Success: the object
//! rests on a table or on other objects (touching one, slower than 5 cm/s,
//! not touching the hand; a stack's block rests on the blocks below it),
//! within `place_tolerance` of its planned position and `max_tilt_deg` of
//! its planned orientation's z axis; every other object stayed within
//! `max_tilt_deg` of its start orientation and `max_clutter_shift` of its
//! start position.
//!
//! Along the whole motion the arm's links are posed by IK of the palm path
//! and checked against the scene (tables and objects other than the held
//! one): each distinct (link, obstacle) pair in contact counts once.

use std::collections::BTreeSet;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::arm::{ArmModel, PosedSolid};
use crate::camera::{Hit, scene_shapes};
use crate::hand::HandModel;
use crate::object::ObjectSpec;
use crate::pose::Pose;
use crate::scene::{Scene, SceneObject, Table};
use crate::solid::{self, Solid};
use crate::world::{SimParams, SimWorld};
use crate::{Error, Result};

/// Timing of the motions and the thresholds that judge them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Thresholds {
    /// Pre-grasp back-off along the palm's −x (m).
    pub pregrasp_distance: f64,
    /// Palm speed on approach, descent and retreat (m/s).
    pub approach_speed: f64,
    /// The guarded approach of an executed plan aims this far past the
    /// grasp pose along the palm's +x, and stops where the hand pushes
    /// (`approach_stop_force`) (m). A plan's grasp is where the open hand clears the planner's
    /// object model, which errs outward (the mirrored partial cloud, voxel
    /// centres), so aiming at it can leave the hand short of the real
    /// object. Labelling ([`label_grasp`]) aims at the grasp pose itself
    /// unless told otherwise ([`LabelApproach`]).
    pub approach_overshoot: f64,
    /// The overshoot stops short where it would bring the open hand's
    /// lowest point closer than this to the top of the object's table (m):
    /// the arm knows where the table is. A top grasp of a low object that
    /// the plan puts a centimetre above the table otherwise pressed the
    /// fingertips into it, and they could not close (every grasp of the
    /// `stack` suite's 6 cm block, `docs/results_analysis.md`, change 15).
    pub approach_table_clearance: f64,
    /// The guarded descent to the place pose stops where the held object
    /// sets down, or the hand touches a table; not down by the place pose,
    /// it goes on at half speed, at most this far below it (m). The object
    /// sits in the hand where the guarded approach and the closing fingers
    /// left it, not where the plan put it (with the approach overshoot,
    /// higher in the hand on a top grasp), so a descent that stops at the
    /// place pose can let go of it in the air. A plan that says how far
    /// below the place it checked the way down
    /// ([`ExecPlan::descent_allowance`]) caps this.
    pub descent_overshoot: f64,
    /// The guarded approach of an executed plan stops where the contact
    /// force on the hand (low-passed over [`FORCE_FILTER_SECONDS`]) passes
    /// this (N; 0: at the first touch, as labelling does by default). A fingertip
    /// that grazes the object's top edge on the way down bends and slides
    /// off it, and a force-guarded arm goes on; stopped at that touch, the
    /// palm was left 2–9 cm short of its grasp and the fingers closed over
    /// the edge and off it (5 of 8 grasps of the benchmark that closed on
    /// air, `docs/results_analysis.md`, change 12).
    pub approach_stop_force: f64,
    /// Time to close the fingers (s).
    pub close_seconds: f64,
    /// Lift after closing (m), straight up.
    pub lift_height: f64,
    /// Time of the lift (s).
    pub lift_seconds: f64,
    /// Hold after the lift (s).
    pub hold_seconds: f64,
    /// Grasp success needs the object to rise this fraction of the lift.
    pub min_lift_fraction: f64,
    /// Largest slip of the object in the hand during lift and hold (m).
    pub max_slip: f64,
    /// Palm speed during transfer (m/s).
    pub transfer_speed: f64,
    /// Time to open the fingers (s).
    pub open_seconds: f64,
    /// Retreat along the palm's −x after opening (m; less where the arm's
    /// reach ends first).
    pub retreat_distance: f64,
    /// Settle time after the retreat (s).
    pub settle_seconds: f64,
    /// Largest distance of the placed object from its planned position (m).
    pub place_tolerance: f64,
    /// Largest tilt of any object, placed or clutter (degrees).
    pub max_tilt_deg: f64,
    /// Largest displacement of a clutter object (m).
    pub max_clutter_shift: f64,
    /// Check the arm every this many physics steps.
    pub arm_check_every: usize,
    /// After the lift the executor may look at the object in the hand and
    /// move the place palm so that the object, as it is held, goes where
    /// the plan put it: the closing fingers push and tip it (by 3 cm and
    /// 11° in two benchmark failures). It corrects at most this far (m),
    /// and only where the arm reaches the corrected place and pre-place
    /// and the retreat from it. 0, the default, never looks: the place
    /// palm is the plan's, as the paper's robot ran it. At 5 cm the
    /// benchmark placed about as many (joint 475 against 477 of 540 on
    /// unreachable-target and 259 against 255 of 288 on clutter-pack,
    /// sequential 442 against 440 and 251 against 247;
    /// `docs/results_analysis.md`, "Measured and not kept").
    pub in_hand_correction: f64,
    /// Standard deviations of that look's position (m) and orientation
    /// (rad) errors: what a camera's pose estimate of the held object errs by.
    pub in_hand_noise: [f64; 2],
}

impl Default for Thresholds {
    fn default() -> Self {
        Self {
            pregrasp_distance: 0.10,
            approach_speed: 0.25,
            approach_overshoot: 0.03,
            approach_table_clearance: 0.002,
            descent_overshoot: 0.05,
            approach_stop_force: 10.0,
            close_seconds: 0.8,
            lift_height: 0.10,
            lift_seconds: 0.5,
            hold_seconds: 1.0,
            min_lift_fraction: 0.5,
            max_slip: 0.03,
            transfer_speed: 0.4,
            open_seconds: 0.6,
            retreat_distance: 0.10,
            settle_seconds: 2.0,
            place_tolerance: 0.05,
            max_tilt_deg: 15.0,
            max_clutter_shift: 0.03,
            arm_check_every: 12,
            in_hand_correction: 0.0,
            in_hand_noise: [0.003, 0.02],
        }
    }
}

fn check_range(name: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(Error::Invalid(format!("{name} = {v} is outside [{lo}, {hi}]")))
    }
}

impl Thresholds {
    /// Checks every field's range (durations up to a minute, speeds up to
    /// 5 m/s, distances up to a metre), so that a bad file cannot stall a
    /// simulation.
    pub fn validate(&self) -> Result<()> {
        for (n, v) in [
            ("close_seconds", self.close_seconds),
            ("lift_seconds", self.lift_seconds),
            ("hold_seconds", self.hold_seconds),
            ("open_seconds", self.open_seconds),
            ("settle_seconds", self.settle_seconds),
        ] {
            check_range(n, v, 0.0, 60.0)?;
        }
        for (n, v) in [("approach_speed", self.approach_speed), ("transfer_speed", self.transfer_speed)] {
            check_range(n, v, 1e-3, 5.0)?;
        }
        check_range("approach_stop_force", self.approach_stop_force, 0.0, 1e4)?;
        for (n, v) in [
            ("pregrasp_distance", self.pregrasp_distance),
            ("approach_overshoot", self.approach_overshoot),
            ("approach_table_clearance", self.approach_table_clearance),
            ("descent_overshoot", self.descent_overshoot),
            ("lift_height", self.lift_height),
            ("max_slip", self.max_slip),
            ("retreat_distance", self.retreat_distance),
            ("place_tolerance", self.place_tolerance),
            ("max_clutter_shift", self.max_clutter_shift),
            ("in_hand_correction", self.in_hand_correction),
            ("in_hand_noise[0]", self.in_hand_noise[0]),
            ("in_hand_noise[1]", self.in_hand_noise[1]),
        ] {
            check_range(n, v, 0.0, 1.0)?;
        }
        check_range("min_lift_fraction", self.min_lift_fraction, 0.0, 1.0)?;
        check_range("max_tilt_deg", self.max_tilt_deg, 0.0, 180.0)?;
        check_range("arm_check_every", self.arm_check_every as f64, 1.0, 1e6)
    }
}

/// A grasp: the palm pose (`reflex_palm` frame, world) and the preshape.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Grasp {
    /// Palm pose in the world.
    pub palm: Pose,
    /// Preshape angle (radians, 0 to π/2).
    #[serde(default)]
    pub preshape: f64,
}

/// What became of a grasp.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraspOutcome {
    /// The grasp held.
    pub success: bool,
    /// Why it failed (empty on success).
    pub reason: String,
    /// How far the object rose during lift and hold (m).
    pub rise: f64,
    /// How far it slid in the hand during lift and hold (m; 0 when the
    /// grasp failed before the hold).
    pub slip: f64,
    /// Whether it touched the hand at the end.
    pub in_hand: bool,
}

/// How a labelled grasp's approach ends.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LabelApproach {
    /// Aimed at the grasp pose itself and stopped at the hand's first
    /// touch: the labels of the shipped networks.
    #[default]
    FirstTouch,
    /// As [`execute`] runs a plan's grasp: aimed `approach_overshoot` past
    /// the grasp pose (less near the table), stopped where the contact
    /// force passes `approach_stop_force`. Of the held-out grasps, 23 %
    /// hold this way against 15 % at the first touch. Networks trained on
    /// these labels rate the planner's executed grasps closer to what
    /// they do, but the joint planner placed fewer with them
    /// (`docs/results_analysis.md`, "Measured and not kept").
    Executed,
}

/// Options of [`label_grasp`].
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default)]
pub struct LabelOptions {
    /// Seed of the execution noise.
    pub seed: u64,
    /// How the approach ends.
    pub approach: LabelApproach,
    /// Standard deviation of the palm's position error (m), per axis.
    pub position_noise: f64,
    /// Standard deviation of the palm's rotation error (rad), per axis.
    pub rotation_noise: f64,
    /// Shake after the hold: amplitude (m) of a vertical 4 Hz oscillation.
    pub shake_amplitude: f64,
    /// Duration of the shake (s).
    pub shake_seconds: f64,
    /// Physics settings.
    pub params: SimParams,
    /// Timing and thresholds.
    pub thresholds: Thresholds,
}

impl Default for LabelOptions {
    fn default() -> Self {
        Self {
            seed: 0,
            approach: LabelApproach::default(),
            position_noise: 0.002,
            rotation_noise: 0.02,
            shake_amplitude: 0.015,
            shake_seconds: 0.5,
            params: SimParams::default(),
            thresholds: Thresholds::default(),
        }
    }
}

impl LabelOptions {
    /// Checks noise, shake and the thresholds.
    pub fn validate(&self) -> Result<()> {
        check_range("position_noise", self.position_noise, 0.0, 0.1)?;
        check_range("rotation_noise", self.rotation_noise, 0.0, 1.0)?;
        check_range("shake_amplitude", self.shake_amplitude, 0.0, 0.1)?;
        check_range("shake_seconds", self.shake_seconds, 0.0, 10.0)?;
        self.thresholds.validate()
    }
}

/// The pose backed off `d` along the palm's −x (the approach axis).
pub fn backed_off(palm: &Isometry3<f64>, d: f64) -> Isometry3<f64> {
    palm * Translation3::new(-d, 0.0, 0.0)
}

/// How far (metres, at most `d`) the retreat from `stopped` along the
/// palm's −x stays within the arm's reach, IK (`reach`, from a palm pose
/// and a seed) followed along it every 5 mm from `q`. The arm stops
/// where its reach ends, as a real one would: a descent that stopped short
/// of the plan (on a neighbour's top, say) can leave the plan's retreat
/// reaching past it near the workspace's edge.
fn reachable_retreat(
    stopped: &Isometry3<f64>,
    d: f64,
    q: &[f64],
    reach: impl Fn(&Isometry3<f64>, &[f64]) -> Option<Vec<f64>>,
) -> f64 {
    const STEP: f64 = 0.005;
    let steps = (d / STEP).ceil() as usize;
    let mut q = q.to_vec();
    for k in 1..=steps {
        let s = (k as f64 * STEP).min(d);
        match reach(&backed_off(stopped, s), &q) {
            Some(next) => q = next,
            None => return (k - 1) as f64 * STEP,
        }
    }
    d
}

/// How far past `grasp` the approach may aim: `overshoot`, less where
/// that would bring the open hand's lowest point within `clearance` of the
/// table top at `table_z`; never less than 0 (the grasp pose itself is the
/// plan's). The hand must be on the approach line (at the pre-grasp).
fn overshoot_above_table(sim: &SimWorld, grasp: &Isometry3<f64>, table_z: f64, overshoot: f64, clearance: f64) -> f64 {
    let (Some(low), Some(palm)) = (sim.hand_lowest_z(), sim.palm_pose()) else { return overshoot };
    // The approach translates the hand along the palm's +x without turning
    // it, so its lowest point keeps its height below the palm.
    let below = palm.translation.z - low;
    let down = -(grasp.rotation * Vector3::x()).z;
    if down <= 1e-6 {
        return overshoot;
    }
    let room = grasp.translation.z - below - (table_z + clearance);
    overshoot.min(room / down).max(0.0)
}

/// The executor's guarded approach to `grasp` of object `obj`: how far
/// past the grasp it aims ([`overshoot_above_table`] over the object's
/// table) and the force that stops it (`None`: the first touch). The hand
/// must be at the pre-grasp.
fn executed_approach(
    sim: &SimWorld,
    scene: &Scene,
    obj: usize,
    grasp: &Isometry3<f64>,
    th: &Thresholds,
) -> (f64, Option<f64>) {
    let stop_force = (th.approach_stop_force > 0.0).then_some(th.approach_stop_force);
    let overshoot = match scene.table(&scene.objects[obj].table) {
        Some(t) => overshoot_above_table(sim, grasp, t.height, th.approach_overshoot, th.approach_table_clearance),
        None => th.approach_overshoot,
    };
    (overshoot, stop_force)
}

fn raised(x: &Isometry3<f64>, dz: f64) -> Isometry3<f64> {
    Translation3::new(0.0, 0.0, dz) * x
}

/// Duration of a move whose mean speed is `speed` (m/s) and mean turn rate
/// at most 1 rad/s.
fn move_seconds(a: &Isometry3<f64>, b: &Isometry3<f64>, speed: f64) -> f64 {
    let d = (a.translation.vector - b.translation.vector).norm();
    let r = (a.rotation.inverse() * b.rotation).angle();
    (d / speed).max(r).max(0.1)
}

/// Something that watches the motion every few steps (the arm check).
trait Watch {
    fn see(&mut self, sim: &SimWorld, palm_target: &Isometry3<f64>);
    /// The arm is known to be at `q` (a planned configuration it passes).
    fn reseed(&mut self, _q: &[f64]) {}
}

struct NoWatch;
impl Watch for NoWatch {
    fn see(&mut self, _: &SimWorld, _: &Isometry3<f64>) {}
}

/// `path` with configurations put between neighbours more than `step`
/// apart (∞-norm), evenly, so that no two in a row are.
pub fn densified(path: &[Vec<f64>], step: f64) -> Vec<Vec<f64>> {
    let mut out: Vec<Vec<f64>> = path.iter().take(1).cloned().collect();
    for w in path.windows(2) {
        let jump = w[0].iter().zip(&w[1]).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        let n = (jump / step).ceil().max(1.0) as usize;
        for k in 1..=n {
            let t = k as f64 / n as f64;
            out.push(w[0].iter().zip(&w[1]).map(|(a, b)| a + t * (b - a)).collect());
        }
    }
    out
}

/// Minimum-jerk time scaling: 0 → 1 with zero velocity and acceleration
/// at both ends, so that moves start and stop smoothly.
fn min_jerk(t: f64) -> f64 {
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

/// Moves the palm to `to` in `seconds` along a straight line and a slerp,
/// with minimum-jerk timing.
fn drive(sim: &mut SimWorld, to: &Isometry3<f64>, seconds: f64, every: usize, w: &mut dyn Watch) {
    drive_until(sim, to, seconds, every, w, &|_| false);
}

/// Moves the palm through `path` without stopping at its corners: each leg
/// a straight line and a slerp taking [`move_seconds`] at `speed`, the
/// whole path on one minimum-jerk time scaling (so it starts and stops at
/// rest, and passes its via points moving). `joints[i]`, where given, is
/// the arm configuration at `path[i]`, handed to the watch as it passes.
fn drive_path(
    sim: &mut SimWorld,
    path: &[Isometry3<f64>],
    joints: &[Option<Vec<f64>>],
    speed: f64,
    every: usize,
    w: &mut dyn Watch,
) {
    let Some(from) = sim.palm_pose() else { return };
    let mut legs: Vec<(Isometry3<f64>, Isometry3<f64>, f64)> = Vec::with_capacity(path.len());
    let mut a = from;
    for b in path {
        legs.push((a, *b, move_seconds(&a, b, speed)));
        a = *b;
    }
    let total: f64 = legs.iter().map(|l| l.2).sum();
    if legs.is_empty() || total <= 0.0 {
        return;
    }
    let n = (total / sim.params().dt).round().max(1.0) as usize;
    let mut passed = 0;
    for k in 1..=n {
        let mut t = min_jerk(k as f64 / n as f64) * total;
        let (mut x, mut leg) = (legs[legs.len() - 1].1, legs.len() - 1);
        for (i, (a, b, secs)) in legs.iter().enumerate() {
            if t <= *secs {
                (x, leg) = (a.lerp_slerp(b, (t / secs).clamp(0.0, 1.0)), i);
                break;
            }
            t -= secs;
        }
        // Via points passed since the last step: the arm is at their joints.
        while passed < leg {
            if let Some(Some(q)) = joints.get(passed) {
                w.reseed(q);
            }
            passed += 1;
        }
        sim.set_palm_target(&x);
        sim.step();
        if k % every.max(1) == 0 || k == n {
            w.see(sim, &x);
        }
    }
}

/// Like [`drive`], but a guarded move: stops after the first step at
/// which `stop` holds; returns where the palm stopped.
fn drive_until(
    sim: &mut SimWorld,
    to: &Isometry3<f64>,
    seconds: f64,
    every: usize,
    w: &mut dyn Watch,
    stop: &dyn Fn(&SimWorld) -> bool,
) -> Isometry3<f64> {
    let Some(from) = sim.palm_pose() else { return *to };
    let n = (seconds / sim.params().dt).round().max(1.0) as usize;
    for k in 1..=n {
        let x = from.lerp_slerp(to, min_jerk(k as f64 / n as f64));
        sim.set_palm_target(&x);
        sim.step();
        if k % every.max(1) == 0 || k == n {
            w.see(sim, &x);
        }
        if stop(sim) {
            return x;
        }
    }
    *to
}

fn hold(sim: &mut SimWorld, seconds: f64, every: usize, w: &mut dyn Watch) {
    if let Some(x) = sim.palm_pose() {
        drive(sim, &x, seconds, every, w);
    }
}

/// Time constant of the low-pass filter on the hand's contact force that
/// the guarded approach reads (s): a wrist force-torque sensor's few tens
/// of milliseconds. rapier's contact impulses spike for a step where a
/// kinematic body meets a dynamic one; the filter passes a sustained push.
pub const FORCE_FILTER_SECONDS: f64 = 0.025;

/// Approach, close, lift, hold (and shake); the hand must already be at
/// the pre-grasp pose. The approach aims `overshoot` metres past `palm`
/// and stops at the first touch, or with `stop_force`, where the contact
/// force on the hand passes it (N).
#[allow(clippy::too_many_arguments)]
fn grasp_motion(
    sim: &mut SimWorld,
    obj: usize,
    palm: &Isometry3<f64>,
    overshoot: f64,
    stop_force: Option<f64>,
    th: &Thresholds,
    shake: Option<(f64, f64)>,
    w: &mut dyn Watch,
) -> GraspOutcome {
    let every = th.arm_check_every;
    let speed = sim.params().finger_speed;
    let aim = palm * Isometry3::translation(overshoot, 0.0, 0.0);
    let seconds = (th.pregrasp_distance + overshoot) / th.approach_speed;
    // A guarded approach: the arm stops where the hand first touches
    // something (an object or a table), or, with a stop force, where the
    // contact force it feels (low-passed, as a wrist sensor's) passes it.
    let palm = &match stop_force {
        Some(limit) => {
            let felt = std::cell::Cell::new(0.0);
            let a = (sim.params().dt / FORCE_FILTER_SECONDS).min(1.0);
            // (The palm on a table makes no force in rapier; a real one
            // would push back at once.)
            drive_until(sim, &aim, seconds, every, w, &|s| {
                felt.set(felt.get() + a * (s.hand_contact_force() - felt.get()));
                felt.get() > limit || s.palm_in_a_table().is_some()
            })
        }
        None => drive_until(sim, &aim, seconds, every, w, &|s| s.hand_in_contact()),
    };
    sim.drive_fingers(speed);
    hold(sim, th.close_seconds, every, w);
    let z0 = sim.object_pose(obj).translation.z;
    let rel0 = sim.palm_pose().map(|p| p.inverse() * sim.object_pose(obj));
    let fail = |reason: String, rise: f64| GraspOutcome { success: false, reason, rise, slip: 0.0, in_hand: false };
    // Early outs (the rest of the motion could not change the verdict):
    // nothing between the fingers, or nothing coming up with the hand.
    if !sim.hand_touches(obj) {
        return fail("the fingers closed without touching the object".into(), 0.0);
    }
    let lifted = raised(palm, th.lift_height);
    drive(sim, &lifted, th.lift_seconds, every, w);
    let rise = sim.object_pose(obj).translation.z - z0;
    if rise < th.min_lift_fraction * th.lift_height && !sim.hand_touches(obj) {
        return fail(format!("object rose {rise:.3} m of the {:.3} m lift", th.lift_height), rise);
    }
    hold(sim, th.hold_seconds, every, w);
    if let Some((amp, secs)) = shake {
        let n = (secs / sim.params().dt).round() as usize;
        for k in 1..=n {
            let t = k as f64 * sim.params().dt;
            sim.set_palm_target(&raised(&lifted, amp * (2.0 * std::f64::consts::PI * 4.0 * t).sin()));
            sim.step();
        }
        drive(sim, &lifted, 0.1, every, w);
    }
    let x_obj = sim.object_pose(obj);
    let rise = x_obj.translation.z - z0;
    let slip = match (rel0, sim.palm_pose()) {
        (Some(r0), Some(p)) => ((p.inverse() * x_obj).translation.vector - r0.translation.vector).norm(),
        _ => f64::INFINITY,
    };
    let in_hand = sim.hand_touches(obj);
    // (`over` and `under` fail a NaN, from a physics blow-up.)
    let reason = if under(rise, th.min_lift_fraction * th.lift_height) {
        format!("object rose {:.3} m of the {:.3} m lift", rise, th.lift_height)
    } else if !in_hand || sim.on_a_table(obj) {
        "object is not held in the hand".to_string()
    } else if over(slip, th.max_slip) {
        format!("object slid {slip:.3} m in the hand")
    } else {
        String::new()
    };
    GraspOutcome { success: reason.is_empty(), reason, rise, slip, in_hand }
}

/// `x` above `limit`, or not a number (a judge fails a NaN measurement).
fn over(x: f64, limit: f64) -> bool {
    x.is_nan() || x > limit
}

/// `x` below `limit`, or not a number.
fn under(x: f64, limit: f64) -> bool {
    x.is_nan() || x < limit
}

/// A one-object scene for labelling: the object on a 1 × 1 m table whose
/// top is at the object pose's height.
pub fn grasp_scene(object: &ObjectSpec, pose: &Pose) -> Scene {
    let p = pose.position;
    Scene {
        robot_base: Pose::default(),
        tables: vec![Table {
            name: "table".into(),
            centre: [p[0], p[1]],
            size: [1.0, 1.0],
            height: p[2],
            friction: 0.8,
        }],
        objects: vec![SceneObject { id: "object".into(), table: "table".into(), object: object.clone(), pose: *pose }],
        target: Some("object".into()),
    }
}

/// `x` moved by a normal error: standard deviation `position` (m) on each
/// axis of its translation, `rotation` (rad) on each axis of a turn in the
/// world frame; deterministic for `seed`.
fn jitter(x: &Isometry3<f64>, position: f64, rotation: f64, seed: u64) -> Result<Isometry3<f64>> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let np = Normal::new(0.0, position).map_err(|e| Error::Invalid(format!("position noise: {e}")))?;
    let nr = Normal::new(0.0, rotation).map_err(|e| Error::Invalid(format!("rotation noise: {e}")))?;
    let dp = Vector3::new(np.sample(&mut rng), np.sample(&mut rng), np.sample(&mut rng));
    let dr = Vector3::new(nr.sample(&mut rng), nr.sample(&mut rng), nr.sample(&mut rng));
    Ok(Isometry3::from_parts(Translation3::from(x.translation.vector + dp), UnitQuaternion::new(dr) * x.rotation))
}

fn perturb(x: &Isometry3<f64>, opts: &LabelOptions) -> Result<Isometry3<f64>> {
    jitter(x, opts.position_noise, opts.rotation_noise, opts.seed)
}

/// The place palm that puts object `obj`, as the hand holds it now (seen
/// with [`Thresholds::in_hand_noise`]), at `planned`, and the arm's
/// configuration there (IK from `seed_q`); `None` where that palm is more
/// than [`Thresholds::in_hand_correction`] from `place` or out of reach.
#[allow(clippy::too_many_arguments)]
fn corrected_place(
    sim: &SimWorld,
    obj: usize,
    planned: &Isometry3<f64>,
    place: &Isometry3<f64>,
    arm: &ArmModel,
    base: &Isometry3<f64>,
    seed_q: &[f64],
    th: &Thresholds,
) -> Result<Option<(Isometry3<f64>, Vec<f64>)>> {
    let Some(palm) = sim.palm_pose() else { return Ok(None) };
    // The look's error, deterministic for the plan (seeded by where the
    // hand holds the object).
    let held = sim.object_pose(obj);
    let t = held.translation.vector;
    let seed = t.x.to_bits() ^ t.y.to_bits().rotate_left(21) ^ t.z.to_bits().rotate_left(42);
    let seen = jitter(&held, th.in_hand_noise[0], th.in_hand_noise[1], seed)?;
    let corrected = planned * (palm.inverse() * seen).inverse();
    if (corrected.translation.vector - place.translation.vector).norm() > th.in_hand_correction {
        return Ok(None);
    }
    // The arm must reach it, the pre-place above it and the retreat from it.
    let reach = |x: &Isometry3<f64>, seed: &[f64]| arm.ik(&(base.inverse() * x), seed);
    let Some(q) = reach(&corrected, seed_q) else { return Ok(None) };
    let ok = reach(&raised(&corrected, th.lift_height), &q).is_some()
        && reach(&backed_off(&corrected, th.retreat_distance), &q).is_some();
    Ok(ok.then_some((corrected, q)))
}

/// Labels a grasp: simulates approach, close, lift, hold and shake of
/// `object` resting at `pose` (its table top at the pose's height) and
/// says whether it held. Deterministic for `opts.seed` (the seed draws
/// the palm's execution error).
pub fn label_grasp(
    hand: &HandModel,
    object: &ObjectSpec,
    pose: &Pose,
    grasp: &Grasp,
    opts: &LabelOptions,
) -> Result<GraspOutcome> {
    grasp.palm.validate("grasp palm").map_err(Error::Invalid)?;
    opts.validate()?;
    let scene = grasp_scene(object, pose);
    let mut sim = SimWorld::new(&scene, &opts.params)?;
    let palm = perturb(&grasp.palm.iso(), opts)?;
    let th = &opts.thresholds;
    sim.add_hand(hand, &backed_off(&palm, th.pregrasp_distance), grasp.preshape)?;
    let shake = (opts.shake_seconds > 0.0).then_some((opts.shake_amplitude, opts.shake_seconds));
    let (overshoot, stop_force) = match opts.approach {
        LabelApproach::Executed => executed_approach(&sim, &scene, 0, &palm, th),
        LabelApproach::FirstTouch => (0.0, None),
    };
    Ok(grasp_motion(&mut sim, 0, &palm, overshoot, stop_force, th, shake, &mut NoWatch))
}

/// A place target or via point: a palm pose (world) or an arm
/// configuration (the palm pose is then its forward kinematics).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Waypoint {
    /// Palm pose in the world.
    Palm {
        /// The pose.
        palm: Pose,
    },
    /// Arm joint values (radians).
    Joints {
        /// The configuration.
        q: Vec<f64>,
    },
}

/// A plan to execute: which object, how to grasp it, where to put it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExecPlan {
    /// Id of the scene object to move.
    pub object: String,
    /// Preshape (radians).
    #[serde(default)]
    pub preshape: f64,
    /// Palm at the grasp.
    pub grasp: Waypoint,
    /// Palm at the placement (the fingers open here).
    pub place: Waypoint,
    /// Via points of the transfer, between the lift and the pre-place pose.
    #[serde(default)]
    pub transfer: Vec<Waypoint>,
    /// The planned object pose; by default the place palm pose times the
    /// object's pose in the palm at the planned grasp.
    #[serde(default)]
    pub object_pose: Option<Pose>,
    /// The arm's joint path from where it starts to the pre-grasp (a
    /// plan's `to_pregrasp` segment). The physics starts with the open hand
    /// at the pre-grasp, so this path is checked kinematically: the arm's
    /// links and the open hand at the plan's preshape
    /// ([`HandModel::open_shapes`]) against the tables and every object,
    /// the one to be picked too, at most [`PATH_CHECK_STEP`] apart, as
    /// phase `to_pregrasp` of the arm report. Empty: not checked.
    #[serde(default)]
    pub to_pregrasp: Vec<Vec<f64>>,
    /// How far below the place pose the plan checked the arm's way down
    /// (m; a plan's `descent_allowance`): a guarded descent that has not
    /// set the object down by the place pose goes on no farther than this,
    /// nor than [`Thresholds::descent_overshoot`]. None: the overshoot alone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub descent_allowance: Option<f64>,
}

/// The largest joint change between two checks of a joint path the arm
/// follows without physics ([`ExecPlan::to_pregrasp`]; radians, ∞-norm):
/// 2 cm of travel at a metre from the joint.
pub const PATH_CHECK_STEP: f64 = 0.02;

/// One clutter object after the placement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClutterReport {
    /// Object id.
    pub id: String,
    /// How far it moved (m).
    pub shift: f64,
    /// How far it tipped (degrees).
    pub tilt_deg: f64,
    /// How far it had moved by the end of the grasp phase (the approach,
    /// the close and the lift; m): what the pick did to it.
    #[serde(default)]
    pub pick_shift: f64,
    /// How far it had tipped by then (degrees).
    #[serde(default)]
    pub pick_tilt_deg: f64,
}

/// What became of a placement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlaceOutcome {
    /// The placement counts.
    pub success: bool,
    /// Why it failed (empty on success).
    pub reason: String,
    /// Distance of the object from its planned position (m).
    pub position_error: f64,
    /// Angle between its z axis and the planned one (degrees).
    pub tilt_deg: f64,
    /// It rests on a table or another object (a stack's block on those
    /// below it), slow and free of the hand.
    pub resting: bool,
    /// Every other object.
    pub clutter: Vec<ClutterReport>,
}

/// Arm collisions along the motion.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ArmReport {
    /// Distinct (link, obstacle) pairs that touched.
    pub collisions: Vec<(String, String)>,
    /// Checks made.
    pub checks: usize,
    /// Checks at which IK found no configuration for the palm pose.
    pub unreachable: usize,
    /// The phases (as in [`PhaseRecord`]) in which those checks were, in order.
    #[serde(default)]
    pub unreachable_in: Vec<String>,
    /// The deepest the palm was in a table at a check (m; 0 if it never
    /// touched one). Deeper than [`PALM_TABLE_DEPTH`] it is a collision,
    /// `("palm", table)` in `collisions`.
    #[serde(default)]
    pub palm_in_table: f64,
}

/// How deep the palm may be in a table before that counts as a collision
/// of the hand with it (m). The guarded motions stop at the palm's first
/// touch, a fraction of a millimetre deep; deeper, the palm (kinematic in
/// the simulation, which rapier lets pass through the fixed tables) has
/// been driven into the table, where a real one would have hit it.
pub const PALM_TABLE_DEPTH: f64 = 0.005;

/// Where the palm and the moved object were at the end of a phase.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhaseRecord {
    /// `grasp` (approach, close, lift, hold), `transfer`, `descend`,
    /// `open`, `retreat` or `settle`.
    pub phase: String,
    /// Simulated time at its end (s).
    pub time: f64,
    /// Palm pose.
    pub palm: Pose,
    /// The moved object's pose.
    pub object: Pose,
}

/// The outcome of executing a plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExecOutcome {
    /// Grasp and placement both succeeded, the arm reached every palm pose
    /// and touched nothing.
    pub success: bool,
    /// The grasp.
    pub grasp: GraspOutcome,
    /// The placement (absent if the grasp failed).
    pub place: Option<PlaceOutcome>,
    /// The arm.
    pub arm: ArmReport,
    /// Final pose of every object.
    pub final_poses: Vec<(String, Pose)>,
    /// The motion, phase by phase.
    pub phases: Vec<PhaseRecord>,
}

/// Judges a placement: object `obj` should rest at `planned`; `start`
/// holds every object's pose before the motion, `picked` every object's
/// pose at the end of the grasp phase (`start` again where nothing was
/// picked), both one pose per scene object. Clutter moved or tipped past
/// the thresholds fails the step either way; the reason says when the
/// pick had already done it. Panics if `start` or `picked` does not hold
/// a pose for every object.
pub fn judge_place(
    sim: &SimWorld,
    scene: &Scene,
    obj: usize,
    planned: &Isometry3<f64>,
    start: &[Isometry3<f64>],
    picked: &[Isometry3<f64>],
    th: &Thresholds,
) -> PlaceOutcome {
    let n = sim.num_objects();
    assert!(
        start.len() == n && picked.len() == n,
        "judge_place: {n} objects, {} and {} poses",
        start.len(),
        picked.len()
    );
    let x = sim.object_pose(obj);
    let position_error = (x.translation.vector - planned.translation.vector).norm();
    let tilt_deg = scene.objects[obj].object.tilt(&x.rotation, &planned.rotation).to_degrees();
    // Supported by a table, or by the objects it was stacked on.
    let (on_table, speed, held) = (sim.object_touches_scene(obj), sim.object_speed(obj), sim.hand_touches(obj));
    let resting = on_table && speed < 0.05 && !held;
    let clutter: Vec<ClutterReport> = (0..n)
        .filter(|&i| i != obj)
        .map(|i| {
            let moved = |y: &Isometry3<f64>| {
                let tilt = scene.objects[i].object.tilt(&y.rotation, &start[i].rotation).to_degrees();
                ((y.translation.vector - start[i].translation.vector).norm(), tilt)
            };
            let (shift, tilt_deg) = moved(&sim.object_pose(i));
            let (pick_shift, pick_tilt_deg) = moved(&picked[i]);
            ClutterReport { id: scene.objects[i].id.clone(), shift, tilt_deg, pick_shift, pick_tilt_deg }
        })
        .collect();
    // (`over` and `under` fail a NaN, from a physics blow-up.)
    let reason = if !resting {
        let why = if !on_table {
            "it touches neither a table nor another object".to_string()
        } else if held {
            "the hand still touches it".to_string()
        } else {
            format!("it still moves at {speed:.2} m/s")
        };
        format!("object is not resting: {why}")
    } else if over(position_error, th.place_tolerance) {
        format!("object is {position_error:.3} m from its planned position")
    } else if over(tilt_deg, th.max_tilt_deg) {
        format!("object is tilted {tilt_deg:.1}° from its planned orientation")
    } else if let Some(c) = clutter.iter().find(|c| over(c.tilt_deg, th.max_tilt_deg)) {
        let by = if over(c.pick_tilt_deg, th.max_tilt_deg) { ", by the pick" } else { "" };
        format!("clutter object {:?} tipped {:.1}°{by}", c.id, c.tilt_deg)
    } else if let Some(c) = clutter.iter().find(|c| over(c.shift, th.max_clutter_shift)) {
        let by = if over(c.pick_shift, th.max_clutter_shift) { ", by the pick" } else { "" };
        format!("clutter object {:?} moved {:.3} m{by}", c.id, c.shift)
    } else {
        String::new()
    };
    PlaceOutcome { success: reason.is_empty(), reason, position_error, tilt_deg, resting, clutter }
}

/// Watches the arm: IK of the palm path, collisions with the scene.
struct ArmWatch<'a> {
    arm: &'a ArmModel,
    scene: &'a Scene,
    base: Isometry3<f64>,
    q: Vec<f64>,
    /// The object in the hand, left out of the obstacles (none before the grasp).
    held: Option<usize>,
    /// The tables, named, in the world.
    statics: Vec<(String, PosedSolid)>,
    /// Each object's solids in its own frame.
    objects: Vec<Vec<PosedSolid>>,
    pairs: BTreeSet<(String, String)>,
    report: ArmReport,
    /// The phase being executed.
    phase: &'static str,
}

impl Watch for ArmWatch<'_> {
    /// IK along a palm path follows the nearest solution of the redundant
    /// arm, which can drift from the plan's branch; where the plan gives
    /// the joints, the check goes on from them.
    fn reseed(&mut self, q: &[f64]) {
        self.q = q.to_vec();
    }

    fn see(&mut self, sim: &SimWorld, palm: &Isometry3<f64>) {
        self.report.checks += 1;
        if let Some((table, depth)) = sim.palm_in_a_table() {
            self.report.palm_in_table = self.report.palm_in_table.max(depth);
            if depth > PALM_TABLE_DEPTH {
                self.pairs.insert(("palm".into(), self.scene.tables[table].name.clone()));
            }
        }
        let target = self.base.inverse() * palm;
        match self.arm.ik(&target, &self.q) {
            Some(q) => self.q = q,
            None => {
                self.report.unreachable += 1;
                if self.report.unreachable_in.last().is_none_or(|p| p != self.phase) {
                    self.report.unreachable_in.push(self.phase.to_string());
                }
                return;
            }
        }
        self.collide(sim);
    }
}

impl ArmWatch<'_> {
    /// The obstacles, named: the tables first (as in `statics`), then every
    /// object but the held one where the simulation has it now.
    fn obstacles(&self, sim: &SimWorld) -> (Vec<String>, Vec<PosedSolid>) {
        let mut names: Vec<String> = self.statics.iter().map(|s| s.0.clone()).collect();
        let mut obstacles: Vec<PosedSolid> = self.statics.iter().map(|(_, s)| s.clone()).collect();
        for (i, (o, solids)) in self.scene.objects.iter().zip(&self.objects).enumerate() {
            if Some(i) == self.held {
                continue;
            }
            let x = sim.object_pose(i);
            for (s, local) in solids {
                obstacles.push((s.clone(), x * local));
                names.push(o.id.clone());
            }
        }
        (names, obstacles)
    }

    /// The arm's links at `self.q` against the scene, the touching pairs
    /// recorded.
    fn collide(&mut self, sim: &SimWorld) {
        let (names, obstacles) = self.obstacles(sim);
        self.collide_arm(&names, &obstacles);
    }

    /// The arm's links at `self.q` against `obstacles` (named by `names`,
    /// as [`obstacles`](Self::obstacles) gives them), the touching pairs
    /// recorded.
    fn collide_arm(&mut self, names: &[String], obstacles: &[PosedSolid]) {
        if let Ok(hits) = self.arm.collisions(&self.base, &self.q, obstacles) {
            for (link, j) in hits {
                self.pairs.insert((link, names[j].clone()));
            }
        }
    }

    /// The open hand (`hand`, [`HandModel::open_shapes`]) on the palm at
    /// `self.q` against the scene, the touching pairs recorded. In a table
    /// the hand counts as the palm does in the physics: deeper than
    /// [`PALM_TABLE_DEPTH`] (a graze of a table is within what the
    /// planner's table, fitted to a noisy cloud, can know); any touch of
    /// an object counts. `obstacles` and `names` as for
    /// [`collide_arm`](Self::collide_arm).
    fn collide_open_hand(&mut self, names: &[String], obstacles: &[PosedSolid], hand: &[(String, PosedSolid)]) {
        let Ok(palm) = self.arm.palm_pose(&self.q) else { return };
        let palm = self.base * palm;
        let tables = self.statics.len();
        for (link, (s, x)) in hand {
            let xw = palm * x;
            for (j, (o, xo)) in obstacles.iter().enumerate() {
                let hit = if j < tables {
                    let depth = -solid::signed_distance(s, &xw, o, xo);
                    if link == "palm" {
                        self.report.palm_in_table = self.report.palm_in_table.max(depth);
                    }
                    depth > PALM_TABLE_DEPTH
                } else {
                    solid::touching(s, &xw, o, xo)
                };
                if hit {
                    self.pairs.insert((link.clone(), names[j].clone()));
                }
            }
        }
    }
}

/// The farthest a plan's palm waypoint may be from the robot's base
/// (metres).
pub const MAX_PALM_DISTANCE: f64 = 2.0;

/// Executes a plan in the scene: grasp, lift, transfer, descend, open,
/// retreat, settle; judges grasp, placement and arm.
pub fn execute(
    scene: &Scene,
    plan: &ExecPlan,
    hand: &HandModel,
    arm: &ArmModel,
    params: &SimParams,
    th: &Thresholds,
) -> Result<ExecOutcome> {
    scene.validate()?;
    th.validate()?;
    let obj = scene
        .object_index(&plan.object)
        .ok_or_else(|| Error::Invalid(format!("plan moves {:?}, which is not in the scene", plan.object)))?;
    let base = scene.robot_base.iso();
    let palm_of = |w: &Waypoint, what: &str| -> Result<Isometry3<f64>> {
        match w {
            Waypoint::Palm { palm } => {
                palm.validate(what).map_err(Error::Invalid)?;
                // The arm reaches about 1.2 m; a palm much farther would be
                // driven to for as long as the distance takes, and no arm
                // follows it.
                let far = (palm.iso().translation.vector - base.translation.vector).norm();
                if far > MAX_PALM_DISTANCE {
                    return Err(Error::Invalid(format!(
                        "{what}: the palm is {far:.3} m from the robot's base (at most {MAX_PALM_DISTANCE} m)"
                    )));
                }
                Ok(palm.iso())
            }
            Waypoint::Joints { q } => {
                arm.check_q(q, what)?;
                Ok(base * arm.palm_pose(q)?)
            }
        }
    };
    let grasp = palm_of(&plan.grasp, "grasp")?;
    let place = palm_of(&plan.place, "place")?;
    let via: Vec<Isometry3<f64>> =
        plan.transfer.iter().map(|w| palm_of(w, "transfer waypoint")).collect::<Result<_>>()?;
    if let Some(d) = plan.descent_allowance
        && !(d.is_finite() && d >= 0.0)
    {
        return Err(Error::Invalid(format!("descent_allowance must be finite and ≥ 0, got {d}")));
    }
    // How far the descent may go on past the place pose.
    let descent_overshoot = plan.descent_allowance.map_or(th.descent_overshoot, |d| d.min(th.descent_overshoot));
    let start_obj = scene.objects[obj].pose.iso();
    let planned = match &plan.object_pose {
        Some(p) => {
            p.validate("object_pose").map_err(Error::Invalid)?;
            p.iso()
        }
        None => place * (grasp.inverse() * start_obj),
    };

    let mut sim = SimWorld::new(scene, params)?;
    let start = sim.object_poses();
    let mut statics = Vec::new();
    for (h, s, x) in scene_shapes(scene) {
        if let Hit::Table(i) = h {
            statics.push((scene.tables[i].name.clone(), (Solid::of(s.as_ref())?, x)));
        }
    }
    let objects = scene
        .objects
        .iter()
        .map(|o| o.object.shapes().into_iter().map(|(s, x)| Ok((Solid::of(s.as_ref())?, x))).collect())
        .collect::<Result<_>>()?;
    let seed_q = match &plan.grasp {
        Waypoint::Joints { q } => q.clone(),
        Waypoint::Palm { .. } => arm.home.clone(),
    };
    let mut watch = ArmWatch {
        arm,
        scene,
        base,
        q: seed_q.clone(),
        held: None,
        statics,
        objects,
        pairs: BTreeSet::new(),
        report: ArmReport::default(),
        phase: "grasp",
    };
    // The way to the pre-grasp, without physics (the hand is put there).
    for q in &plan.to_pregrasp {
        arm.check_q(q, "to_pregrasp position")?;
    }
    watch.phase = "to_pregrasp";
    let open_hand = if plan.to_pregrasp.is_empty() { vec![] } else { hand.open_shapes(plan.preshape)? };
    // Nothing moves before the physics starts: one set of obstacles.
    let (names, obstacles) = watch.obstacles(&sim);
    for q in densified(&plan.to_pregrasp, PATH_CHECK_STEP) {
        watch.report.checks += 1;
        watch.q = q;
        watch.collide_arm(&names, &obstacles);
        watch.collide_open_hand(&names, &obstacles, &open_hand);
    }
    watch.q = seed_q;
    watch.phase = "grasp";
    watch.held = Some(obj);
    let pregrasp = backed_off(&grasp, th.pregrasp_distance);
    sim.add_hand(hand, &pregrasp, plan.preshape)?;
    watch.see(&sim, &pregrasp);
    let (overshoot, stop_force) = executed_approach(&sim, scene, obj, &grasp, th);
    let g = grasp_motion(&mut sim, obj, &grasp, overshoot, stop_force, th, None, &mut watch);
    let mut phases = Vec::new();
    let record = |sim: &SimWorld, phase: &str, phases: &mut Vec<PhaseRecord>| {
        phases.push(PhaseRecord {
            phase: phase.into(),
            time: sim.time(),
            palm: Pose::from_iso(&sim.palm_pose().unwrap_or_else(Isometry3::identity)),
            object: Pose::from_iso(&sim.object_pose(obj)),
        })
    };
    record(&sim, "grasp", &mut phases);
    let picked = sim.object_poses();
    let every = th.arm_check_every;
    let place_outcome = if g.success {
        let planned_q = match &plan.place {
            Waypoint::Joints { q } => Some(q.clone()),
            Waypoint::Palm { .. } => None,
        };
        // With the in-hand look, the place palm that puts the object as it
        // is held where the plan has it (the plan's where that is not allowed).
        let looked = if th.in_hand_correction > 0.0 {
            let seed_q = planned_q.clone().unwrap_or_else(|| watch.q.clone());
            corrected_place(&sim, obj, &planned, &place, arm, &base, &seed_q, th)?
        } else {
            None
        };
        let (place, place_q) = match looked {
            Some((x, q)) => (x, Some(q)),
            None => (place, planned_q),
        };
        let preplace = raised(&place, th.lift_height);
        let path: Vec<Isometry3<f64>> = via.iter().copied().chain([preplace]).collect();
        watch.phase = "transfer";
        let joints: Vec<Option<Vec<f64>>> = plan
            .transfer
            .iter()
            .map(|w| match w {
                Waypoint::Joints { q } => Some(q.clone()),
                Waypoint::Palm { .. } => None,
            })
            .collect();
        drive_path(&mut sim, &path, &joints, th.transfer_speed, every, &mut watch);
        record(&sim, "transfer", &mut phases);
        // Out of the hand by the pre-place: it fell on the way.
        let dropped = !sim.hand_touches(obj);
        watch.phase = "descend";
        // The descent and the retreat are near the planned place configuration.
        if let Some(q) = &place_q {
            watch.reseed(q);
        }
        // A guarded descent: stop when the held object sets down on
        // something (the table, or the objects it is stacked on), or the
        // hand touches a table. A neighbour the object brushes on the way
        // down does not stop it. Not down by the place pose, it goes on at
        // half the speed, up to `descent_overshoot` below it (no farther
        // than the plan checked the way down).
        let landed = |s: &SimWorld| s.object_lands(obj) || s.hand_touches_a_table();
        let mut place = drive_until(&mut sim, &place, th.lift_height / th.approach_speed, every, &mut watch, &landed);
        if descent_overshoot > 0.0 && !landed(&sim) {
            let seconds = 2.0 * descent_overshoot / th.approach_speed;
            place = drive_until(&mut sim, &raised(&place, -descent_overshoot), seconds, every, &mut watch, &landed);
        }
        record(&sim, "descend", &mut phases);
        watch.phase = "open";
        sim.drive_fingers(-sim.params().finger_speed);
        hold(&mut sim, th.open_seconds, every, &mut watch);
        record(&sim, "open", &mut phases);
        watch.phase = "retreat";
        let reach = |x: &Isometry3<f64>, q: &[f64]| arm.ik(&(base.inverse() * x), q);
        // At the approach speed over the distance it goes (the reach may
        // cut it short; a tenth of a second at least).
        let distance = reachable_retreat(&place, th.retreat_distance, &watch.q, reach);
        let retreat = backed_off(&place, distance);
        drive(&mut sim, &retreat, (distance / th.approach_speed).max(0.1), every, &mut watch);
        record(&sim, "retreat", &mut phases);
        hold(&mut sim, th.settle_seconds, every, &mut NoWatch);
        record(&sim, "settle", &mut phases);
        let mut judged = judge_place(&sim, scene, obj, &planned, &start, &picked, th);
        if dropped {
            judged.success = false;
            judged.reason = "the object fell out of the hand on the transfer".into();
        }
        Some(judged)
    } else {
        None
    };
    let mut arm_report = watch.report;
    arm_report.collisions = watch.pairs.into_iter().collect();
    let success = g.success
        && place_outcome.as_ref().is_some_and(|p| p.success)
        && arm_report.collisions.is_empty()
        && arm_report.unreachable == 0;
    let final_poses =
        scene.objects.iter().enumerate().map(|(i, o)| (o.id.clone(), Pose::from_iso(&sim.object_pose(i)))).collect();
    Ok(ExecOutcome { success, grasp: g, place: place_outcome, arm: arm_report, final_poses, phases })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn the_retreat_stops_where_the_arms_reach_ends() {
        // The palm pointing down, 70 cm out from the base: straight up, the
        // wrist leaves the arm's reach long before 50 cm.
        let arm = ArmModel::bundled().unwrap();
        let down = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
        let stopped = Isometry3::from_parts(Translation3::new(0.7, 0.0, 0.2), down);
        assert!((stopped.rotation * Vector3::x() + Vector3::z()).norm() < 1e-12, "the palm's x points down");
        let q = arm.ik(&stopped, &arm.home).expect("the stop is reachable");
        let reach = |x: &Isometry3<f64>, q: &[f64]| arm.ik(x, q);
        let s = reachable_retreat(&stopped, 0.5, &q, reach);
        assert!(s > 0.05 && s < 0.5, "retreat {s:.3} m: not at the reach's edge, the test says nothing");
        // Reachable there, and 1 cm farther no IK from any of 40 random
        // seeds reaches (a brute-force look, not the walk's one seed).
        assert!(arm.ik(&backed_off(&stopped, s), &q).is_some());
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        let beyond = backed_off(&stopped, s + 0.01);
        let (lo, hi) = arm.limits();
        for _ in 0..40 {
            let seed: Vec<f64> = (0..arm.dof()).map(|i| rng.random_range(lo[i]..hi[i])).collect();
            assert!(arm.ik(&beyond, &seed).is_none(), "reached {:.3} m from {seed:?}", s + 0.01);
        }
        // Where all of it is within reach, the whole distance.
        assert_eq!(reachable_retreat(&stopped, s - 0.02, &q, reach), s - 0.02);
        // Nothing reachable: no retreat.
        assert_eq!(reachable_retreat(&stopped, 0.1, &q, |_: &Isometry3<f64>, _: &[f64]| None), 0.0);
    }
}
