//! The planner's answer.

use nalgebra::Isometry3;
use serde_json::{Value, json};

/// Which planner.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PlannerKind {
    /// Grasp and placement solved together (the paper's method).
    Joint,
    /// The grasp alone, then the placement for that grasp.
    Sequential,
    /// Sampled grasps × sampled placements, paired, refined locally.
    Sampling,
}

impl PlannerKind {
    /// `joint`, `sequential` or `sampling`.
    pub fn name(self) -> &'static str {
        match self {
            PlannerKind::Joint => "joint",
            PlannerKind::Sequential => "sequential",
            PlannerKind::Sampling => "sampling",
        }
    }

    /// Every planner.
    pub const ALL: [PlannerKind; 3] = [PlannerKind::Joint, PlannerKind::Sequential, PlannerKind::Sampling];
}

impl std::str::FromStr for PlannerKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        PlannerKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("unknown planner '{s}': expected joint, sequential or sampling"))
    }
}

/// How planning ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlanStatus {
    /// A feasible grasp, placement and motion.
    Success,
    /// No start reached a point meeting every constraint.
    Infeasible,
    /// No grasp or no placement could be reached by the arm.
    Unreachable,
    /// Grasp and placement found, but a motion segment has no path.
    NoPath,
    /// The deadline passed.
    Timeout,
    /// Something failed inside (a NaN from a network, …).
    Error,
}

impl PlanStatus {
    /// Lower-case name (`success`, `infeasible`, …).
    pub fn name(self) -> &'static str {
        match self {
            PlanStatus::Success => "success",
            PlanStatus::Infeasible => "infeasible",
            PlanStatus::Unreachable => "unreachable",
            PlanStatus::NoPath => "no_path",
            PlanStatus::Timeout => "timeout",
            PlanStatus::Error => "error",
        }
    }
}

/// The smallest margin of a named constraint at the solution: ≥ 0 when met.
#[derive(Clone, Debug, PartialEq)]
pub struct Margin {
    /// Constraint name.
    pub name: String,
    /// Smallest `min(value − lower, upper − value)` over its rows (metres or radians).
    pub margin: f64,
    /// Its number of rows.
    pub rows: usize,
}

/// One motion segment of the trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    /// `to_pregrasp`, `approach`, `lift`, `transfer`, `descend`, `retreat`.
    pub name: String,
    /// Whether the object is in the hand.
    pub carrying: bool,
    /// Whether the palm moves on a straight line (orientation slerped), as
    /// opposed to a joint-space path from RRT-Connect.
    pub cartesian: bool,
    /// The geometric path: for a Cartesian segment its two ends, else the
    /// joint-space waypoints, straight edges between them.
    pub waypoints: Vec<Vec<f64>>,
    /// Times (seconds, from the start of the whole trajectory).
    pub times: Vec<f64>,
    /// Arm joint vectors at those times.
    pub positions: Vec<Vec<f64>>,
}

/// Seconds per stage.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Timings {
    /// Building SDFs and the object model.
    pub sdf: f64,
    /// Network encoding, grasp samples, their back-off and IK.
    pub priors: f64,
    /// The optimisation, with the footprint prior of the placements it
    /// starts from (computed per grasp, inside each planner's solve).
    pub solve: f64,
    /// Motion planning.
    pub motion: f64,
    /// End to end.
    pub total: f64,
}

/// A pick-and-place plan (or why there is none).
#[derive(Clone, Debug)]
pub struct Plan {
    /// How it ended.
    pub status: PlanStatus,
    /// Why, in words (empty on success).
    pub reason: String,
    /// Which planner made it.
    pub planner: PlannerKind,
    /// Palm pose at the grasp (world).
    pub grasp_palm: Isometry3<f64>,
    /// Palm pose at the place (world).
    pub place_palm: Isometry3<f64>,
    /// Hand preshape (radians).
    pub preshape: f64,
    /// Arm joints at the grasp.
    pub q_grasp: Vec<f64>,
    /// Arm joints at the place.
    pub q_place: Vec<f64>,
    /// Maps the object's points from where they were seen to where they are placed.
    pub place_transform: Isometry3<f64>,
    /// The object frame's pose at the place.
    pub object_pose: Isometry3<f64>,
    /// The SDF clearance the placed object keeps from the place scene
    /// (metres): the options' `object_clearance` (`stack_clearance` for a
    /// stacking task), or their `fallback_clearance` where no plan kept it.
    pub object_clearance: f64,
    /// How far the palm can go on straight down below the place pose with
    /// the arm and the hand clear of the place and pick scenes (metres; the
    /// tables are left out: a guarded descent stops where the hand touches
    /// one). Checked in steps of [`DESCENT_STEP`], at most the options'
    /// `descent_allowance`; 0 where the motion was not planned. An
    /// executor's guarded descent that has not set the object down by the
    /// place pose may go on this far.
    pub descent_allowance: f64,
    /// Predicted grasp success probability F.
    pub grasp_probability: f64,
    /// Placement cost H and likelihood G = exp(−α H).
    pub place_cost: f64,
    /// G.
    pub place_likelihood: f64,
    /// The solver's objective.
    pub objective: f64,
    /// Margins of every constraint.
    pub margins: Vec<Margin>,
    /// The motion, segment by segment (empty unless the motion was planned).
    pub trajectory: Vec<Segment>,
    /// Seconds per stage.
    pub timings: Timings,
    /// Candidates tried: solver starts (joint: its own and its staged
    /// solve's, `PlannerOptions::staged_start`; sequential: both stages
    /// together), or sampled grasp × placement pairs (sampling); both
    /// attempts' where the planner retried at the fallback clearance (as
    /// are the timings).
    pub starts: usize,
    /// Solves that ended feasible (joint: its own and the staged solve's
    /// placement stage; sequential: of the placement stage; sampling: of
    /// the refined pairs).
    pub feasible_starts: usize,
}

/// The step in which the way down below the place pose is checked
/// ([`Plan::descent_allowance`]; metres).
pub const DESCENT_STEP: f64 = 0.005;

/// `{"position":[x,y,z],"quaternion":[x,y,z,w]}` (as `jpp fk` prints).
pub fn pose_json(x: &Isometry3<f64>) -> Value {
    let q = x.rotation.into_inner();
    json!({
        "position": [x.translation.x, x.translation.y, x.translation.z],
        "quaternion": [q.i, q.j, q.k, q.w],
    })
}

impl Plan {
    /// Whether the plan can be executed.
    pub fn succeeded(&self) -> bool {
        self.status == PlanStatus::Success
    }

    /// The plan as JSON (poses as in [`pose_json`]).
    pub fn to_json(&self) -> Value {
        let finite = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
        json!({
            "status": self.status.name(),
            "reason": self.reason,
            "planner": self.planner.name(),
            "grasp_palm": pose_json(&self.grasp_palm),
            "place_palm": pose_json(&self.place_palm),
            "preshape": self.preshape,
            "q_grasp": self.q_grasp,
            "q_place": self.q_place,
            "place_transform": pose_json(&self.place_transform),
            "object_pose": pose_json(&self.object_pose),
            "object_clearance": self.object_clearance,
            "descent_allowance": self.descent_allowance,
            "grasp_probability": finite(self.grasp_probability),
            "place_cost": finite(self.place_cost),
            "place_likelihood": finite(self.place_likelihood),
            "objective": finite(self.objective),
            "margins": self.margins.iter().map(|m| json!({"name": m.name, "margin": finite(m.margin), "rows": m.rows})).collect::<Vec<_>>(),
            "trajectory": self.trajectory.iter().map(|s| json!({
                "segment": s.name, "carrying": s.carrying, "cartesian": s.cartesian,
                "waypoints": s.waypoints, "times": s.times, "positions": s.positions,
            })).collect::<Vec<_>>(),
            "timings": {
                "sdf": self.timings.sdf, "priors": self.timings.priors, "solve": self.timings.solve,
                "motion": self.timings.motion, "total": self.timings.total,
            },
            "starts": self.starts,
            "feasible_starts": self.feasible_starts,
        })
    }
}
