//! The joint pick-and-place planner (paper Eq. 4) and its two baselines.
//!
//! ```text
//! Scene (clouds, table) ──SceneModel::build──▶ place/grasp SDFs, object points, voxel grid
//!   ──encoder──▶ features ──MDN──▶ grasp samples ──IK──▶ q_g starts
//!   ──footprint prior (per grasp)──▶ (x, y, yaw) ──IK──▶ q_p starts
//!   ──augmented Lagrangian / projected BFGS, multi-start──▶ best feasible
//!     z = [q_g | s | q_p | q_pg | q_pp] (grasp, preshape, place, pre-grasp, pre-place)
//!   ──motion (Cartesian segments + RRT-Connect)──▶ Plan
//! ```
//!
//! - [`PlannerKind::Joint`] solves grasp and placement together, from
//!   paired grasp and placement starts and from the two-stage solution
//!   (`PlannerOptions::staged_start`), which is also a candidate.
//! - [`PlannerKind::Sequential`] solves the grasp alone (grasp cost and
//!   grasp-side constraints), freezes it, then solves the placement.
//! - [`PlannerKind::Sampling`] pairs MDN grasps with footprint placements,
//!   ranks the pairs by objective and feasibility, and refines the best few
//!   with a short local solve.
//!
//! All three share the costs, the constraints, the priors and the motion
//! planner, so their differences are the method's. Failing to plan is a
//! [`Plan`] with a [`PlanStatus`] and a reason; `Err` is for bad input.

mod costs;
mod plan;
mod prior;
mod problem;
mod robot;
mod round;
mod scene;

use std::sync::Arc;
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rayon::prelude::*;

pub use costs::{InlineCost, PackCost, PlaceCost, PoseGradient, StackCost, TargetCost, Task};
pub use plan::{DESCENT_STEP, Margin, Plan, PlanStatus, PlannerKind, Segment, Timings, pose_json};
pub use prior::YAWS;
pub use robot::{HandArm, RobotLinks, SpherePoses};
pub use round::{Band, RoundFit};
pub use scene::{ObjectModel, Scene, SceneModel, SceneOptions, Table, check_place_span};

use crate::grasp::{GraspConfig, GraspModel};
use crate::motion::{MotionOptions, edge_is_valid, time_parametrize};
use crate::solver::{LineSearch, Problem, SolveResult, SolverOptions, solve_multistart};
use crate::{Error, Result};
use problem::{Parts, Shared};

/// Everything that can be tuned; the defaults are what `jpp plan` uses.
#[derive(Clone, Debug)]
pub struct PlannerOptions {
    /// Weight of −ln F (grasp).
    pub grasp_weight: f64,
    /// The grasp's predicted success probability F stays at least this
    /// (a constraint; 0, the default, turns it off): the placement may not
    /// buy reach with a grasp the classifier does not believe in. At 0.6 it
    /// did not raise grasp success in jpp-sim's unreachable-target trials
    /// (the classifier over-rates the grasps the optimiser finds there).
    pub min_grasp_probability: f64,
    /// Weight of −ln p(grasp) under the MDN prior (0: the classifier alone).
    pub prior_weight: f64,
    /// Weight of α H (placement). At 1 the objective is the paper's
    /// −ln F − ln L (the log of the probability that both succeed, were L
    /// one); the paper's code uses 15 : 1. With jpp's classifier 15 bought
    /// reach with grasps that drop. The default, 0.5, was chosen in jpp-sim
    /// once the joint solve found its optima (`staged_start`): over six
    /// scene seeds × planner seeds 0–2, the joint planner placed 470 of 540
    /// `unreachable-target` and 246 of 288 `clutter-pack` runs at 0.5,
    /// against 453 and 244 at 1 (sequential 443 and 239 at 0.5, 435 and 239
    /// at 1); the likelihood at the executed pose was 0.110 against 0.116
    /// (`docs/results_analysis.md`, change 17). A task whose placement
    /// matters more than a sure grasp wants a higher weight.
    pub place_weight: f64,
    /// SDF clearance of the placed object's points (metres). It covers the
    /// models' errors (the place SDF's unseen backs, the mirrored object
    /// cloud) and where the object really sits in the hand: after the
    /// guarded approach and the closing fingers, 1–3 cm and a few degrees
    /// from the plan. In jpp-sim over six seeds (276 trials) 1, 1.5, 2, 3
    /// and 4 cm placed 200, 205, 220, 228 and (unreachable-target only)
    /// 130 of 180 against 147 (`docs/results_analysis.md`, change 10).
    pub object_clearance: f64,
    /// SDF clearance of the placed object's points when the task rests it
    /// on the place scene (stacking, `PlaceCost::rests_on_the_scene`):
    /// there the SDF's nearest surface is the support itself (metres).
    pub stack_clearance: f64,
    /// Where no plan keeps the object's clearance (`object_clearance`, or
    /// `stack_clearance` for a stacking task), the planner tries once more
    /// with this narrower one (metres; 0, or one no narrower, turns the
    /// retry off). It retries when the solve found nothing feasible or no
    /// collision-free reachable placement, and the deadline has not passed;
    /// not after a grasp out of the arm's reach, no grasp meeting the
    /// grasp-side constraints, or a failed motion. [`Plan::object_clearance`]
    /// says which the plan keeps; its timings and start counts are both
    /// attempts'. In jpp-sim over six seeds (276 trials)
    /// 1 cm turned 2 of the joint planner's 9 trials without a plan into
    /// successes, and 7 of sequential's 34 (`docs/results_analysis.md`,
    /// change 11).
    pub fallback_clearance: f64,
    /// SDF clearance of the robot's spheres (metres).
    pub hand_clearance: f64,
    /// SDF clearance of the open hand's spheres from the object at the grasp
    /// (metres; may be negative; ∞ turns the constraint off). A hand that
    /// pushes into the object stops short of its grasp on a force-limited
    /// arm, and the object then sits in the palm elsewhere than planned.
    pub hand_object_clearance: f64,
    /// Clearance of the robot's spheres from the table and the pick surface (metres).
    pub table_margin: f64,
    /// Grasp and place configurations stay this far inside the joint limits
    /// (radians); a joint whose range is 4 margins or less keeps its whole
    /// range instead.
    pub joint_margin: f64,
    /// The placed object stays this far inside the table's edges (metres).
    pub footprint_margin: f64,
    /// Largest x, y component of the placed object's up axis (upright tasks;
    /// ≈ radians of tilt). Free-orientation tasks (stacking) keep the same
    /// bound on the z components of the two frame axes other than the one
    /// nearest vertical: the object rests on a face of its frame's box,
    /// not on an edge.
    pub upright_tolerance: f64,
    /// The placed object's bottom is this far above the table, [min, max]
    /// (metres; the min applies to every task, the max to upright ones).
    pub rest_gap: [f64; 2],
    /// Grasps drawn from the MDN prior.
    pub grasp_samples: usize,
    /// The prior's grasps are commanded palm poses: the arm approaches
    /// along the palm's x axis and stops where the hand first touches (as
    /// the data set's labeller did), so many lie inside the object model.
    /// Each such sample is backed off along its approach, at most this far
    /// (metres), until the open hand clears the object model by
    /// `hand_object_clearance`, and is rated and refined there. 0 turns it
    /// off (samples stay where drawn and the solve has to move them out).
    pub grasp_backoff: f64,
    /// The grasp stays inside the prior's level set holding this share of
    /// its samples (where the classifier was trained). 0.75 (over two sets of
    /// planner seeds) and 0.6 placed no more in jpp-sim's unreachable-target
    /// trials (`docs/results_analysis.md`, "Measured and not kept").
    pub prior_mass: f64,
    /// Best grasps used as starts (joint, sequential).
    pub grasp_starts: usize,
    /// Placements per grasp used as starts (joint).
    pub places_per_grasp: usize,
    /// Best grasps whose placements the joint planner pairs and ranks.
    pub joint_grasp_pool: usize,
    /// The joint planner also solves the two-stage way (the best grasp
    /// alone, then the placement for it, as the sequential planner does)
    /// and starts the joint solve from that solution too, so that it never
    /// ends worse on its own objective than picking first.
    pub staged_start: bool,
    /// Footprint placements tried by IK for the sequential planner's grasp
    /// (half as many per grasp for the joint planner's pool).
    pub place_tries: usize,
    /// Grasps the sampling planner pairs with placements.
    pub sampling_grasps: usize,
    /// Placements per grasp of the sampling planner.
    pub sampling_places: usize,
    /// Best pairs the sampling planner refines.
    pub sampling_refine: usize,
    /// Cell of the footprint prior's grid (metres).
    pub prior_cell: f64,
    /// Solver settings.
    pub solver: SolverOptions,
    /// A result is feasible when no constraint is missed by more than this.
    pub feasibility_tolerance: f64,
    /// Plan the motion after the solve.
    pub plan_motion: bool,
    /// Feasible solutions (best first, distinct) whose motion is tried.
    pub motion_attempts: usize,
    /// RRT-Connect settings.
    pub motion: MotionOptions,
    /// The pre-grasp and pre-place configurations may miss their poses by
    /// this much: [position (metres), orientation (≈ radians)].
    pub pre_pose_tolerance: [f64; 2],
    /// Weight of `½ |q_pre − q|²`, which keeps the pre-grasp and pre-place
    /// configurations on the IK branch of the grasp and the place.
    pub pre_near_weight: f64,
    /// Pre-grasp distance along the palm's −x (metres).
    pub pregrasp_distance: f64,
    /// Retreat distance after the release, along the palm's −x (metres).
    pub retreat_distance: f64,
    /// How far below the place pose the motion checks the palm's way
    /// straight down (metres; the plan's [`Plan::descent_allowance`]). An
    /// executor's guarded descent that has not set the object down by the
    /// place pose (the object held higher in the hand than planned) goes on
    /// down, and the arm must stay clear of the clutter there too.
    pub descent_allowance: f64,
    /// Lift and pre-place height (metres).
    pub lift_height: f64,
    /// The transfer rises this much above the higher of the lift and the
    /// pre-place before it crosses over (metres); 0 for one straight line.
    pub transfer_clearance: f64,
    /// On the transfer the carried object keeps this clearance from the
    /// scene, except within 5 cm (horizontally) of its two ends, where it
    /// falls to 0; the up-and-over crossing rises up to 0.2 m more for it.
    /// Where no transfer can keep it, the planner falls back to none (metres).
    pub carry_clearance: f64,
    /// On the transfer the carried object tilts at most this much from
    /// upright (its orientation at the grasp), or from its tilt at the
    /// place if that is more: for a cup of coffee, or a grasp that holds
    /// an object upright but not on its side. Where no transfer keeps it,
    /// the planner falls back to none. Radians; the default, π, leaves the
    /// tilt free: in jpp-sim a limit of 30° placed no more objects and
    /// cost 11–22 % more plan time (docs/results_analysis.md, change 8).
    pub carry_tilt: f64,
    /// The solve asks the pre-grasp and pre-place to be reachable this much
    /// farther out than the motion goes (metres), so that the straight
    /// segments stay inside the workspace.
    pub reach_slack: f64,
    /// Clearance of spheres and carried points during motion (metres).
    pub motion_clearance: f64,
    /// Joint velocity limit for the time parametrisation (rad/s).
    pub max_velocity: f64,
    /// Joint acceleration limit (rad/s²).
    pub max_acceleration: f64,
    /// Arm configuration the motion starts from (default: the robot's home).
    pub start: Option<Vec<f64>>,
    /// Seed of every random choice: the same seed gives the same plan.
    pub seed: u64,
    /// Give up (status `timeout`) when the grasp sampling or the solve
    /// ends after this; each solve also stops at its first outer iteration
    /// past it (a BFGS subproblem runs to its end). The motion stage is not
    /// started after it, but one started before runs to its end, and its
    /// plan is kept.
    pub deadline: Option<Duration>,
    /// How the scene is built.
    pub scene: SceneOptions,
}

impl Default for PlannerOptions {
    fn default() -> Self {
        Self {
            grasp_weight: 1.0,
            prior_weight: 0.25,
            min_grasp_probability: 0.0,
            place_weight: 0.5,
            object_clearance: 0.03,
            stack_clearance: 0.01,
            fallback_clearance: 0.01,
            hand_clearance: 0.01,
            hand_object_clearance: 0.0,
            table_margin: 0.005,
            joint_margin: 0.15,
            footprint_margin: 0.04,
            upright_tolerance: 0.01,
            rest_gap: [0.002, 0.012],
            grasp_samples: 64,
            grasp_backoff: 0.15,
            prior_mass: 0.9,
            grasp_starts: 3,
            places_per_grasp: 2,
            joint_grasp_pool: 12,
            staged_start: true,
            place_tries: 32,
            sampling_grasps: 30,
            sampling_places: 15,
            sampling_refine: 4,
            prior_cell: 0.015,
            solver: SolverOptions {
                opt_tol: 1e-1,
                feas_tol: 3e-4,
                max_outer: 15,
                max_inner: 40,
                inner_ftol: 1e-7,
                // The inner solver the planner was tuned with: the SDF terms
                // are only piecewise smooth, and on the benchmark suites
                // (6 seeds) L-BFGS-B's Moré–Thuente search with 10 pairs
                // left more trials without a plan (35 of 180, against 26)
                // for the same place success (docs/benchmarks.md).
                inner_line_search: LineSearch::Backtracking,
                inner_memory: usize::MAX,
                penalty_initial: 100.0,
                ..SolverOptions::default()
            },
            feasibility_tolerance: 1e-3,
            plan_motion: true,
            motion_attempts: 3,
            motion: MotionOptions { max_iterations: 3000, ..MotionOptions::default() },
            pre_pose_tolerance: [0.002, 0.01],
            pre_near_weight: 0.1,
            pregrasp_distance: 0.10,
            retreat_distance: 0.10,
            descent_allowance: 0.05,
            lift_height: 0.1,
            transfer_clearance: 0.1,
            carry_clearance: 0.03,
            carry_tilt: std::f64::consts::PI,
            reach_slack: 0.03,
            motion_clearance: 0.002,
            max_velocity: 1.0,
            max_acceleration: 2.0,
            start: None,
            seed: 0,
            deadline: None,
            scene: SceneOptions::default(),
        }
    }
}

/// The most [`PlannerOptions::grasp_backoff`] may be (metres): a hand
/// farther than this from the object is not grasping it.
pub const MAX_GRASP_BACKOFF: f64 = 1.0;

impl PlannerOptions {
    /// The most local solves (solver runs, each from one start) one
    /// attempt of a `kind` plan makes with these options; the retry at the
    /// fallback clearance makes as many again. Sequential: a grasp solve
    /// per grasp start, then `places_per_grasp` placement solves per grasp
    /// start for the best grasp; joint: as many joint solves as the
    /// sequential planner's placement solves, and with `staged_start` the
    /// sequential planner's solves and one more joint solve from their
    /// result; sampling: the refined pairs. Fewer where fewer starts are
    /// found. What "given the same compute" compares (`jpp bench`'s
    /// `sequential-matched`).
    pub fn max_local_solves(&self, kind: PlannerKind) -> usize {
        let pairs = self.grasp_starts.saturating_mul(self.places_per_grasp);
        let sequential = self.grasp_starts.saturating_add(pairs);
        match kind {
            PlannerKind::Sequential => sequential,
            PlannerKind::Joint if self.staged_start => pairs.saturating_add(1).saturating_add(sequential),
            PlannerKind::Joint => pairs,
            PlannerKind::Sampling => self.sampling_refine,
        }
    }

    /// Checks counts, distances and weights, and that the table leaves room
    /// inside the footprint margin.
    pub fn validate(&self, table: &Table) -> Result<()> {
        let counts = [
            ("grasp_samples", self.grasp_samples),
            ("grasp_starts", self.grasp_starts),
            ("places_per_grasp", self.places_per_grasp),
            ("joint_grasp_pool", self.joint_grasp_pool),
            ("place_tries", self.place_tries),
            ("sampling_grasps", self.sampling_grasps),
            ("sampling_places", self.sampling_places),
            ("sampling_refine", self.sampling_refine),
            ("motion_attempts", self.motion_attempts),
        ];
        if let Some((name, _)) = counts.iter().find(|c| c.1 == 0) {
            return Err(Error::InvalidInput(format!("planner option {name} must be at least 1")));
        }
        let non_negative = [
            ("grasp_weight", self.grasp_weight),
            ("prior_weight", self.prior_weight),
            ("place_weight", self.place_weight),
            ("object_clearance", self.object_clearance),
            ("stack_clearance", self.stack_clearance),
            ("fallback_clearance", self.fallback_clearance),
            ("hand_clearance", self.hand_clearance),
            ("table_margin", self.table_margin),
            ("joint_margin", self.joint_margin),
            ("footprint_margin", self.footprint_margin),
            ("pre_near_weight", self.pre_near_weight),
            ("pregrasp_distance", self.pregrasp_distance),
            ("retreat_distance", self.retreat_distance),
            ("descent_allowance", self.descent_allowance),
            ("lift_height", self.lift_height),
            ("transfer_clearance", self.transfer_clearance),
            ("carry_clearance", self.carry_clearance),
            ("carry_tilt", self.carry_tilt),
            ("reach_slack", self.reach_slack),
            ("motion_clearance", self.motion_clearance),
            ("min_grasp_probability", self.min_grasp_probability),
            ("grasp_backoff", self.grasp_backoff),
        ];
        if let Some((name, v)) = non_negative.iter().find(|c| !(c.1.is_finite() && c.1 >= 0.0)) {
            return Err(Error::InvalidInput(format!("planner option {name} must be finite and ≥ 0, got {v}")));
        }
        // The footprint prior dilates the clutter by the object's clearance
        // and walks a disc of the hand's around each low hand sphere, cell
        // by cell.
        for (name, v) in [
            ("object_clearance", self.object_clearance),
            ("stack_clearance", self.stack_clearance),
            ("fallback_clearance", self.fallback_clearance),
            ("hand_clearance", self.hand_clearance),
        ] {
            if v > MAX_CLEARANCE {
                return Err(Error::InvalidInput(format!(
                    "planner option {name} must be at most {MAX_CLEARANCE} m, got {v}"
                )));
            }
        }
        // Each prior sample walks back to contact in 5 mm steps.
        if self.grasp_backoff > MAX_GRASP_BACKOFF {
            return Err(Error::InvalidInput(format!(
                "planner option grasp_backoff must be at most {MAX_GRASP_BACKOFF} m, got {}",
                self.grasp_backoff
            )));
        }
        let positive = [
            ("upright_tolerance", self.upright_tolerance),
            ("prior_cell", self.prior_cell),
            ("feasibility_tolerance", self.feasibility_tolerance),
            ("max_velocity", self.max_velocity),
            ("max_acceleration", self.max_acceleration),
            ("pre_pose_tolerance[0]", self.pre_pose_tolerance[0]),
            ("pre_pose_tolerance[1]", self.pre_pose_tolerance[1]),
        ];
        if let Some((name, v)) = positive.iter().find(|c| !(c.1.is_finite() && c.1 > 0.0)) {
            return Err(Error::InvalidInput(format!("planner option {name} must be finite and > 0, got {v}")));
        }
        // (A probability: 1 or more no grasp meets; a percentage is a slip.)
        if self.min_grasp_probability >= 1.0 {
            return Err(Error::InvalidInput(format!(
                "planner option min_grasp_probability is a probability below 1, got {}",
                self.min_grasp_probability
            )));
        }
        if !(self.prior_mass > 0.0 && self.prior_mass <= 1.0) {
            return Err(Error::InvalidInput(format!(
                "planner option prior_mass must be in (0, 1], got {}",
                self.prior_mass
            )));
        }
        if self.hand_object_clearance.is_nan() || self.hand_object_clearance == f64::NEG_INFINITY {
            return Err(Error::InvalidInput(format!(
                "planner option hand_object_clearance must be a number or +inf (off), got {}",
                self.hand_object_clearance
            )));
        }
        let [lo, hi] = self.rest_gap;
        if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi) {
            return Err(Error::InvalidInput(format!(
                "planner option rest_gap must be 0 ≤ min ≤ max, got {:?}",
                self.rest_gap
            )));
        }
        let room = (table.max[0] - table.min[0]).min(table.max[1] - table.min[1]);
        if room <= 2.0 * self.footprint_margin {
            return Err(Error::InvalidInput(format!(
                "the table ({room:.3} m across) leaves no room inside the footprint margin of {} m",
                self.footprint_margin
            )));
        }
        // Sizes whose arrays would not fit in memory.
        let cells = (table.max[0] - table.min[0]) * (table.max[1] - table.min[1]) / (self.prior_cell * self.prior_cell);
        if cells > MAX_PRIOR_CELLS {
            return Err(Error::InvalidInput(format!(
                "planner option prior_cell {} makes the footprint prior's grid {cells:.3e} cells over the table (at \
                 most {MAX_PRIOR_CELLS:e})",
                self.prior_cell
            )));
        }
        // (What the motion planner would refuse after the solve; 0
        // iterations is allowed: the straight edge only.)
        let m = &self.motion;
        for (name, v) in [("motion.step", m.step), ("motion.edge_resolution", m.edge_resolution)] {
            if self.plan_motion && !(v.is_finite() && v > 0.0) {
                return Err(Error::InvalidInput(format!("planner option {name} must be finite and > 0, got {v}")));
            }
        }
        if self.grasp_samples > MAX_GRASP_SAMPLES {
            return Err(Error::InvalidInput(format!(
                "planner option grasp_samples must be at most {MAX_GRASP_SAMPLES}, got {}",
                self.grasp_samples
            )));
        }
        Ok(())
    }
}

/// The most cells the footprint prior's grid over the table may have (a
/// 1 m square table at 3.2 mm; the default, 1.5 cm, gives about 2 000 on
/// the benchmark's place table). Each grasp the prior places checks every
/// cell at 12 yaws against every cell the object and the low hand cover.
const MAX_PRIOR_CELLS: f64 = 1e5;
/// The largest object, stack, fallback and hand clearance (metres): more
/// is not a tabletop's clearance, and the footprint prior's work grows
/// with its square.
const MAX_CLEARANCE: f64 = 0.25;
/// The most grasps the MDN prior may be asked to draw.
const MAX_GRASP_SAMPLES: usize = 1_000_000;

/// Metres of palm travel a radian of palm turn counts as, in choosing a
/// transfer.
const TURN_LENGTH: f64 = 0.1;
/// How much higher each try of the transfer's crossing goes (metres).
const CROSSING_STEP: f64 = 0.05;
/// How far above its first height the transfer's crossing may go (metres).
const CROSSING_RISE: f64 = 0.2;
/// Within this distance of the transfer's ends the carried object's
/// clearance falls linearly from `carry_clearance` to 0 (metres).
const CARRY_RAMP: f64 = 0.05;

/// The planner: a robot and a grasp model, reused across requests.
pub struct Planner {
    robot: HandArm,
    model: Arc<GraspModel>,
}

/// A grasp start: arm joints, preshape, −ln F and the grasp-side violation.
#[derive(Clone, Debug)]
struct GraspStart {
    q: Vec<f64>,
    s: f64,
    cost: f64,
    violation: f64,
}

/// A stage's result: the solution with (starts, feasible starts), or why
/// there is none with the starts tried.
type Outcome = std::result::Result<(Vec<Solved>, (usize, usize)), (PlanStatus, String, usize)>;

/// A finished optimisation: the point and how good it is.
struct Solved {
    z: Vec<f64>,
    objective: f64,
    violation: f64,
}

/// Margins per constraint at `z`, in the problem's order.
fn margins(problem: &Problem, z: &[f64]) -> Result<Vec<Margin>> {
    let rows = problem.num_constraint_rows();
    let mut values = vec![0.0; rows];
    let mut jac = faer::Mat::zeros(rows, problem.num_vars());
    problem.eval_constraints(z, &mut values, &mut jac)?;
    let (lo, hi) = problem.constraint_bounds();
    let mut out: Vec<Margin> = Vec::new();
    for r in 0..rows {
        let name = problem.row_name(r).map(|(n, _)| n).unwrap_or("?");
        let m = (values[r] - lo[r]).min(hi[r] - values[r]);
        let m = if m.is_nan() { f64::NEG_INFINITY } else { m };
        match out.last_mut() {
            Some(last) if last.name == name => {
                last.margin = last.margin.min(m);
                last.rows += 1;
            }
            _ => out.push(Margin { name: name.to_string(), margin: m, rows: 1 }),
        }
    }
    Ok(out)
}

/// `z` with the place configuration where the motion's descent ends. (The
/// solve's pre-place configuration stays: it stands `reach_slack` higher
/// than the motion's, only to show that the descent's top is reachable.)
fn as_moved(l: &problem::Layout, z: &[f64], segments: &[Segment]) -> Vec<f64> {
    match segments.iter().find(|g| g.name == "descend").and_then(|g| g.positions.last()) {
        Some(q) => l.join(l.qg(z), l.s(z), q, l.qpg(z), l.qpp(z)),
        None => z.to_vec(),
    }
}

fn worst(m: &[Margin]) -> f64 {
    m.iter().map(|m| -m.margin).fold(0.0, f64::max)
}

impl Planner {
    /// A planner for `robot` with grasp networks `model`.
    pub fn new(robot: HandArm, model: Arc<GraspModel>) -> Self {
        Self { robot, model }
    }

    /// The bundled robot at the world origin and the shipped networks.
    pub fn bundled() -> Result<Self> {
        Ok(Self::new(HandArm::bundled(Isometry3::identity())?, Arc::new(GraspModel::bundled()?)))
    }

    /// The robot.
    pub fn robot(&self) -> &HandArm {
        &self.robot
    }

    /// Plans a pick and place of `scene.object` for `task`.
    pub fn plan(&self, scene: &Scene, task: &Task, kind: PlannerKind, opts: &PlannerOptions) -> Result<Plan> {
        let start = Instant::now();
        let model = SceneModel::build(scene, &opts.scene)?;
        self.plan_in(model, task, kind, opts, start)
    }

    /// Plans in a scene built earlier (a daemon's cached scene); `start` is
    /// when the request arrived, for the timings and the deadline. Where no
    /// plan keeps the object's clearance, it tries once more with
    /// [`PlannerOptions::fallback_clearance`].
    pub fn plan_in(
        &self,
        scene: SceneModel,
        task: &Task,
        kind: PlannerKind,
        opts: &PlannerOptions,
        start: Instant,
    ) -> Result<Plan> {
        let (first, retry) = self.plan_once(scene, task, kind, opts, start)?;
        let Some(sh) = retry else { return Ok(first) };
        let (kept, narrower) = (sh.object_clearance(), opts.fallback_clearance);
        let late = opts.deadline.is_some_and(|d| start.elapsed() > d);
        if late || !(narrower > 0.0 && narrower < kept) {
            return Ok(first);
        }
        let o = PlannerOptions {
            object_clearance: opts.object_clearance.min(narrower),
            stack_clearance: opts.stack_clearance.min(narrower),
            fallback_clearance: 0.0,
            ..opts.clone()
        };
        // The scene back from the first attempt (cloned only if a problem
        // still holds it).
        let scene = Arc::try_unwrap(sh).map_or_else(|sh| sh.scene.clone(), |sh| sh.scene);
        let (mut second, _) = self.plan_once(scene, task, kind, &o, start)?;
        // Both attempts' work counts.
        let add = |p: &mut Plan, q: &Plan| {
            p.timings.priors += q.timings.priors;
            p.timings.solve += q.timings.solve;
            p.timings.motion += q.timings.motion;
            p.starts += q.starts;
            p.feasible_starts += q.feasible_starts;
        };
        // A plan at the narrower clearance, or one that got as far as the
        // motion there, says more than the first attempt's failure; and a
        // retry the deadline cut short is a timeout, as the first would be.
        if second.succeeded() || matches!(second.status, PlanStatus::NoPath | PlanStatus::Timeout) {
            add(&mut second, &first);
            if !second.succeeded() {
                second.reason = format!("at the fallback clearance of {narrower} m: {}", second.reason);
            }
            return Ok(second);
        }
        let mut plan = first;
        add(&mut plan, &second);
        plan.timings.total = second.timings.total;
        plan.reason = format!("{}; nor with the fallback clearance of {narrower} m: {}", plan.reason, second.reason);
        Ok(plan)
    }

    /// One attempt; with it, where a narrower object clearance might have
    /// found a plan (nothing feasible, or no placement), its problem data.
    fn plan_once(
        &self,
        scene: SceneModel,
        task: &Task,
        kind: PlannerKind,
        opts: &PlannerOptions,
        start: Instant,
    ) -> Result<(Plan, Option<Arc<Shared>>)> {
        opts.validate(&scene.table)?;
        task.validate()?;
        // The motion planner samples within the arm's limits: say so now,
        // not after the solve.
        let arm = self.robot.arm();
        if opts.plan_motion
            && let Some(j) = (0..arm.dof()).find(|&j| !(arm.lower()[j].is_finite() && arm.upper()[j].is_finite()))
        {
            return Err(Error::InvalidInput(format!(
                "arm joint '{}' has no finite limits (a continuous joint): motion planning samples within them; \
                 give it limits in the URDF, or plan without the motion",
                arm.joint_names()[j]
            )));
        }
        // The deadline also bounds each solve, not only the stages between them.
        // One too far off for an `Instant` (centuries) bounds nothing.
        let solver = SolverOptions {
            deadline: opts.deadline.and_then(|d| start.checked_add(d)).or(opts.solver.deadline),
            ..opts.solver
        };
        let opts = &PlannerOptions { solver, ..opts.clone() };
        let sdf_seconds = scene.build_seconds;
        let t_prior = Instant::now();
        let encoding = self.model.encode(&scene.object.voxels)?;
        let mixture = self.model.prior(&encoding)?;
        let cost = task.cost(&scene);
        let home = opts.start.clone().unwrap_or_else(|| self.robot.home.clone());
        let dof = self.robot.arm().dof();
        if home.len() != dof {
            return Err(Error::SizeMismatch { what: "start configuration".into(), expected: dof, got: home.len() });
        }
        if !self.robot.within_limits(&home, 1e-9) {
            return Err(Error::InvalidInput("the start configuration is outside the joint limits".into()));
        }
        // Within them exactly (the motion planner allows no slack).
        let arm = self.robot.arm();
        // A motion step too fine for these limits, refused before the
        // solve rather than after it.
        if opts.plan_motion {
            crate::motion::check_options(arm.lower(), arm.upper(), &opts.motion)
                .map_err(|e| Error::InvalidInput(format!("planner option motion: {e}")))?;
        }
        let home: Vec<f64> =
            home.iter().zip(arm.lower().iter().zip(arm.upper())).map(|(q, (l, u))| q.clamp(*l, *u)).collect();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(opts.seed);
        let samples = mixture.sample_grasps(&mut rng, opts.grasp_samples, self.robot.preshape_limits);
        // The prior's level set holding `prior_mass` of its samples.
        let mut dens: Vec<f64> = samples.iter().map(|g| mixture.log_density(&g.to_vector())).collect();
        dens.sort_by(f64::total_cmp);
        let floor_at = ((1.0 - opts.prior_mass.clamp(0.0, 1.0)) * dens.len() as f64).floor() as usize;
        let prior_floor = dens.get(floor_at.min(dens.len().saturating_sub(1))).copied().unwrap_or(f64::NEG_INFINITY);
        let sh = Arc::new(Shared {
            id: problem::next_id(),
            robot: self.robot.clone(),
            scene,
            model: self.model.clone(),
            encoding,
            mixture,
            prior_floor,
            cost,
            opts: opts.clone(),
        });
        let full = problem::build(&sh, Parts::Joint, &[])?;
        let grasps = self.grasp_starts(&sh, &samples, &home, opts)?;
        let mut timings = Timings { sdf: sdf_seconds, priors: t_prior.elapsed().as_secs_f64(), ..Timings::default() };
        let mut plan = self.empty_plan(kind, &sh, &home, timings);
        let timed_out = |plan: &mut Plan| match opts.deadline {
            Some(d) if start.elapsed() > d => {
                plan.status = PlanStatus::Timeout;
                plan.reason = format!("the deadline of {:.3} s passed", d.as_secs_f64());
                plan.timings.total = start.elapsed().as_secs_f64();
                true
            }
            _ => false,
        };
        if grasps.is_empty() {
            plan.status = PlanStatus::Unreachable;
            plan.reason = format!("none of {} sampled grasps is reachable by the arm", samples.len());
            plan.timings.total = start.elapsed().as_secs_f64();
            return Ok((plan, None));
        }
        if timed_out(&mut plan) {
            return Ok((plan, None));
        }
        let t_solve = Instant::now();
        let outcome = match kind {
            PlannerKind::Joint => self.solve_joint(&sh, &full, &grasps, &home, opts)?,
            PlannerKind::Sequential => self.solve_sequential(&sh, &grasps, &home, opts)?,
            PlannerKind::Sampling => self.solve_sampling(&sh, &full, &grasps, opts)?,
        };
        timings.solve = t_solve.elapsed().as_secs_f64();
        plan.timings = timings;
        let (solutions, starts) = match outcome {
            Err((status, reason, starts)) => {
                plan.status = status;
                plan.reason = reason;
                plan.starts = starts;
                plan.timings.total = start.elapsed().as_secs_f64();
                // A stage cut short by the deadline (sequential's grasp
                // stage, say) is a timeout, as after a solution.
                if timed_out(&mut plan) {
                    return Ok((plan, None));
                }
                // No placement: a narrower clearance leaves more room. (An
                // infeasible grasp stage, sequential's, it does not change.)
                let narrower_may_help = status == PlanStatus::Unreachable;
                return Ok((plan, narrower_may_help.then_some(sh)));
            }
            Ok(x) => x,
        };
        plan.starts = starts.0;
        plan.feasible_starts = starts.1;
        let best = &solutions[0];
        self.fill_solution(&sh, &full, best, &mut plan)?;
        // A solve cut short by the deadline is a timeout, feasible or not.
        if timed_out(&mut plan) {
            return Ok((plan, None));
        }
        if best.violation > opts.feasibility_tolerance {
            plan.status = PlanStatus::Infeasible;
            let mut missed: Vec<&Margin> =
                plan.margins.iter().filter(|m| m.margin < -opts.feasibility_tolerance).collect();
            missed.sort_by(|a, b| a.margin.total_cmp(&b.margin));
            plan.reason = format!(
                "no start met every constraint; the best missed {}",
                missed.iter().map(|m| format!("{} by {:.4}", m.name, -m.margin)).collect::<Vec<_>>().join(", ")
            );
            plan.timings.total = start.elapsed().as_secs_f64();
            return Ok((plan, Some(sh)));
        }
        if opts.plan_motion {
            // The motion of the best feasible solution, else of the next
            // distinct ones (Eq. 4g is checked after the solve).
            let t_motion = Instant::now();
            let mut tried: Vec<&Vec<f64>> = Vec::new();
            let mut first_failure = None;
            for sol in solutions.iter().filter(|s| s.violation <= opts.feasibility_tolerance) {
                if tried.len() >= opts.motion_attempts.max(1) {
                    break;
                }
                if tried.iter().any(|z| max_jump(z, &sol.z) < 1e-3) {
                    continue;
                }
                tried.push(&sol.z);
                match self.motion(&sh, &home, &sol.z, opts)? {
                    Ok((segments, allowance)) => {
                        // The place configuration is where the descent ends:
                        // the transfer may re-solve it on its IK branch, and
                        // then it must meet the solve's constraints too.
                        let moved = as_moved(&sh.layout(), &sol.z, &segments);
                        // (Its joints need not keep `joint_margin` from
                        // their limits: that margin leaves room for the
                        // motions in and out, which are planned now.)
                        let m = margins(&full, &moved)?;
                        let missed: Vec<&str> = m
                            .iter()
                            .filter(|m| m.margin < -opts.feasibility_tolerance)
                            .map(|m| m.name.as_str())
                            .collect();
                        if !missed.is_empty() {
                            first_failure.get_or_insert(format!(
                                "descend: the place configuration on the transfer's IK branch misses {}",
                                missed.join(", ")
                            ));
                            continue;
                        }
                        // The plan's poses stay the solve's (the re-solved
                        // configuration reaches the same palm pose to
                        // rounding); its joints and margins are the motion's.
                        self.fill_solution(&sh, &full, sol, &mut plan)?;
                        plan.q_place = sh.layout().qp(&moved).to_vec();
                        plan.margins = m;
                        plan.trajectory = segments;
                        plan.descent_allowance = allowance;
                        first_failure = None;
                        break;
                    }
                    Err(reason) => {
                        first_failure.get_or_insert(reason);
                    }
                }
            }
            plan.timings.motion = t_motion.elapsed().as_secs_f64();
            if let Some(reason) = first_failure {
                plan.status = PlanStatus::NoPath;
                plan.reason = if tried.len() > 1 {
                    format!("{reason} (and for the {} next feasible solutions)", tried.len() - 1)
                } else {
                    reason
                };
                plan.timings.total = start.elapsed().as_secs_f64();
                return Ok((plan, None));
            }
        }
        // A plan finished after the deadline is still a plan: the deadline
        // only stops stages from starting.
        plan.status = PlanStatus::Success;
        plan.timings.total = start.elapsed().as_secs_f64();
        Ok((plan, None))
    }

    fn empty_plan(&self, kind: PlannerKind, sh: &Shared, home: &[f64], timings: Timings) -> Plan {
        Plan {
            status: PlanStatus::Error,
            reason: String::new(),
            planner: kind,
            grasp_palm: Isometry3::identity(),
            place_palm: Isometry3::identity(),
            preshape: 0.0,
            q_grasp: home.to_vec(),
            q_place: home.to_vec(),
            place_transform: Isometry3::identity(),
            object_pose: sh.scene.object.frame.pose,
            object_clearance: sh.object_clearance(),
            descent_allowance: 0.0,
            grasp_probability: f64::NAN,
            place_cost: f64::NAN,
            place_likelihood: 0.0,
            objective: f64::NAN,
            margins: vec![],
            trajectory: vec![],
            timings,
            starts: 0,
            feasible_starts: 0,
        }
    }

    /// Reachable MDN grasps, best first (feasible grasp side, then −ln F).
    fn grasp_starts(
        &self,
        sh: &Arc<Shared>,
        samples: &[GraspConfig],
        home: &[f64],
        opts: &PlannerOptions,
    ) -> Result<Vec<GraspStart>> {
        let frame = sh.scene.object.frame;
        let backed;
        let samples = if opts.grasp_backoff > 0.0 && opts.hand_object_clearance.is_finite() {
            backed = prior::backed_off(sh, samples, home);
            &backed[..]
        } else {
            samples
        };
        let reached: Vec<(Vec<f64>, f64)> = samples
            .par_iter()
            .enumerate()
            .filter_map(|(i, g)| {
                let palm = g.palm_world(&frame);
                self.robot.ik(&palm, home, 3, opts.seed ^ i as u64).map(|q| (q, g.preshape))
            })
            .collect();
        if reached.is_empty() {
            return Ok(vec![]);
        }
        let configs: Vec<_> =
            reached.iter().map(|(q, s)| self.robot.palm(q).map(|x| sh.grasp_config(&x, *s))).collect::<Result<_>>()?;
        let heads = self.model.head(&sh.encoding, &configs)?;
        let grasp_side = problem::build(sh, Parts::GraspOnly, &[])?;
        let l = sh.layout();
        let mut out: Vec<GraspStart> = reached
            .into_iter()
            .zip(heads)
            .map(|((q, s), h)| {
                let z = self.with_pre(sh, l.join(&q, s, &q, &q, &q), opts.seed);
                let violation = margins(&grasp_side, &z).map(|m| worst(&m)).unwrap_or(f64::INFINITY);
                GraspStart { q, s, cost: -h.log_success(), violation }
            })
            .collect();
        let tol = opts.feasibility_tolerance;
        out.sort_by(|a, b| (a.violation > tol).cmp(&(b.violation > tol)).then(a.cost.total_cmp(&b.cost)));
        Ok(out)
    }

    /// `z` with its pre-grasp and pre-place blocks set by IK from the grasp
    /// and place configurations (left as they are where IK fails).
    fn with_pre(&self, sh: &Shared, mut z: Vec<f64>, seed: u64) -> Vec<f64> {
        let l = sh.layout();
        for place in [false, true] {
            let q = if place { l.qp(&z) } else { l.qg(&z) }.to_vec();
            let Ok(x) = self.robot.palm(&q) else { continue };
            if let Some(pre) = self.robot.ik(&problem::pre_pose(sh, &x, place), &q, 2, seed) {
                let o = l.pre_offset(place);
                z[o..o + l.n].copy_from_slice(&pre);
            }
        }
        z
    }

    /// Upright placements for a grasp, turned into place configurations by IK.
    fn place_starts(&self, sh: &Shared, g: &GraspStart, count: usize, tries: usize, seed: u64) -> Vec<Vec<f64>> {
        let Ok(xg) = self.robot.palm(&g.q) else { return vec![] };
        let mut out = Vec::new();
        for (i, c) in prior::footprint_candidates(sh, &g.q, g.s, tries).into_iter().enumerate() {
            if out.len() >= count {
                break;
            }
            if let Some(qp) = self.robot.ik(&(c.t * xg), &g.q, 2, seed ^ (i as u64) << 8) {
                out.push(self.with_pre(sh, sh.layout().join(&g.q, g.s, &qp, &g.q, &qp), seed));
            }
        }
        out
    }

    /// Solves from every start; the feasible result with the lowest objective
    /// wins (else the least violating). Returns it and (starts, feasible).
    fn best_of(
        &self,
        problem: &Problem,
        starts: &[Vec<f64>],
        solver: &SolverOptions,
        tol: f64,
    ) -> Result<(Vec<Solved>, (usize, usize))> {
        if starts.is_empty() {
            return Err(Error::InvalidInput("no solver starts".into()));
        }
        let results = solve_multistart(problem, starts, solver)?.results;
        let solved: Vec<Solved> = results
            .into_iter()
            .map(|r: SolveResult| {
                let violation = margins(problem, &r.x).map(|m| worst(&m)).unwrap_or(f64::INFINITY);
                let objective = if r.objective.is_finite() { r.objective } else { f64::INFINITY };
                Solved { z: r.x, objective, violation }
            })
            .collect();
        let feasible = solved.iter().filter(|s| s.violation <= tol).count();
        let mut solved = solved;
        sort_solved(&mut solved, tol);
        Ok((solved, (starts.len(), feasible)))
    }

    fn solve_joint(
        &self,
        sh: &Arc<Shared>,
        full: &Problem,
        grasps: &[GraspStart],
        home: &[f64],
        opts: &PlannerOptions,
    ) -> Result<Outcome> {
        // Starts paired by the joint objective: for each of the best grasps,
        // its best reachable footprint placements; the pairs with the
        // lowest objective (at most `places_per_grasp` per grasp) win.
        let pool = grasps.len().min(opts.joint_grasp_pool.max(opts.grasp_starts));
        let tol = opts.feasibility_tolerance;
        let pairs: Vec<Vec<f64>> = grasps[..pool]
            .par_iter()
            .enumerate()
            .flat_map_iter(|(i, g)| {
                // (Half the tries of a sequential start each, one at least.)
                self.place_starts(sh, g, opts.places_per_grasp, (opts.place_tries / 2).max(1), opts.seed ^ i as u64)
            })
            .collect();
        // The two-stage solution (the best grasp alone, then the placement
        // for it: the sequential planner's) is a point of the same problem.
        // It joins the candidates and is one more start, so the joint solve
        // never ends worse on its own objective than picking first would
        // have. (Only the best: the stage's other solutions, near copies of
        // it, would take the motion attempts from the joint solve's own.)
        let mut staged: Vec<Solved> = Vec::new();
        let (mut staged_starts, mut staged_feasible) = (0, 0);
        if opts.staged_start {
            match self.solve_sequential(sh, grasps, home, opts)? {
                Ok((solved, (n, f))) => {
                    (staged_starts, staged_feasible) = (n, f);
                    staged =
                        solved.into_iter().take(1).filter(|s| s.violation <= tol).map(|s| rescore(full, s.z)).collect();
                }
                // No placement for its grasp: its grasp solves still count.
                Err((_, _, n)) => staged_starts = n,
            }
        }
        if pairs.is_empty() && staged.is_empty() {
            return Ok(Err((PlanStatus::Unreachable, no_place_reason(pool), staged_starts)));
        }
        let mut starts: Vec<Vec<f64>> =
            rank(full, pairs, tol).into_iter().take(opts.grasp_starts.saturating_mul(opts.places_per_grasp)).collect();
        starts.extend(staged.iter().map(|s| s.z.clone()));
        let (mut solved, (n, feasible)) = self.best_of(full, &starts, &opts.solver, tol)?;
        let counts = (n + staged_starts, feasible + staged_feasible);
        solved.extend(staged);
        sort_solved(&mut solved, tol);
        Ok(Ok((solved, counts)))
    }

    fn solve_sequential(
        &self,
        sh: &Arc<Shared>,
        grasps: &[GraspStart],
        home: &[f64],
        opts: &PlannerOptions,
    ) -> Result<Outcome> {
        let l = sh.layout();
        // 1. The grasp alone (q_p pinned: it does not enter the grasp problem).
        let mut pin_place: Vec<(usize, f64)> = (0..l.n).map(|j| (l.n + 1 + j, home[j])).collect();
        pin_place.extend((0..l.n).map(|j| (l.pre_offset(true) + j, home[j])));
        let grasp_problem = problem::build(sh, Parts::GraspOnly, &pin_place)?;
        let starts: Vec<Vec<f64>> = grasps
            .iter()
            .take(opts.grasp_starts)
            .map(|g| self.with_pre(sh, l.join(&g.q, g.s, home, &g.q, home), opts.seed))
            .collect();
        let (ranked, counts) = self.best_of(&grasp_problem, &starts, &opts.solver, opts.feasibility_tolerance)?;
        let g = &ranked[0];
        if g.violation > opts.feasibility_tolerance {
            return Ok(Err((PlanStatus::Infeasible, "no grasp met the grasp-side constraints".into(), counts.0)));
        }
        let grasp = GraspStart { q: l.qg(&g.z).to_vec(), s: l.s(&g.z), cost: g.objective, violation: g.violation };
        let pregrasp = l.qpg(&g.z).to_vec();
        // 2. The placement for that grasp.
        let mut starts = self.place_starts(
            sh,
            &grasp,
            opts.grasp_starts.saturating_mul(opts.places_per_grasp),
            opts.place_tries,
            opts.seed,
        );
        if starts.is_empty() {
            return Ok(Err((PlanStatus::Unreachable, no_place_reason(1), counts.0)));
        }
        let mut pin_grasp: Vec<(usize, f64)> = (0..l.n).map(|j| (j, grasp.q[j])).collect();
        pin_grasp.push((l.n, grasp.s));
        pin_grasp.extend((0..l.n).map(|j| (l.pre_offset(false) + j, pregrasp[j])));
        for z in &mut starts {
            z[l.pre_offset(false)..l.pre_offset(true)].copy_from_slice(&pregrasp);
        }
        let place_problem = problem::build(sh, Parts::Joint, &pin_grasp)?;
        let (best, c2) = self.best_of(&place_problem, &starts, &opts.solver, opts.feasibility_tolerance)?;
        Ok(Ok((best, (counts.0 + c2.0, c2.1))))
    }

    fn solve_sampling(
        &self,
        sh: &Arc<Shared>,
        full: &Problem,
        grasps: &[GraspStart],
        opts: &PlannerOptions,
    ) -> Result<Outcome> {
        let pairs: Vec<Vec<f64>> = grasps
            .par_iter()
            .take(opts.sampling_grasps)
            .enumerate()
            .flat_map_iter(|(i, g)| {
                self.place_starts(sh, g, opts.sampling_places, opts.sampling_places, opts.seed ^ i as u64)
            })
            .collect();
        if pairs.is_empty() {
            return Ok(Err((PlanStatus::Unreachable, no_place_reason(opts.sampling_grasps.min(grasps.len())), 0)));
        }
        let tol = opts.feasibility_tolerance;
        let sampled = pairs.len();
        let refine: Vec<Vec<f64>> = rank(full, pairs, tol).into_iter().take(opts.sampling_refine).collect();
        let short = SolverOptions { max_outer: 6, max_inner: 40, ..opts.solver };
        let (best, c) = self.best_of(full, &refine, &short, tol)?;
        Ok(Ok((best, (sampled, c.1))))
    }

    /// Fills the plan's solution fields from `z`.
    fn fill_solution(&self, sh: &Shared, full: &Problem, s: &Solved, plan: &mut Plan) -> Result<()> {
        let l = sh.layout();
        let k = sh.kin(&s.z)?;
        plan.grasp_palm = k.xg;
        plan.place_palm = k.xp;
        plan.preshape = l.s(&s.z);
        plan.q_grasp = l.qg(&s.z).to_vec();
        plan.q_place = l.qp(&s.z).to_vec();
        plan.place_transform = k.t;
        plan.object_pose = k.pose;
        let head = self.model.head(&sh.encoding, &[sh.grasp_config(&k.xg, plan.preshape)])?;
        plan.grasp_probability = head[0].probability();
        let pts = sh.placed_points(&k.t);
        plan.place_cost = sh.cost.eval(&k.pose, &pts, &mut PoseGradient::default());
        plan.place_likelihood = (-sh.cost.alpha() * plan.place_cost).exp();
        let mut g = vec![0.0; s.z.len()];
        plan.objective = full.eval_cost(&s.z, &mut g)?;
        plan.margins = margins(full, &s.z)?;
        Ok(())
    }

    /// Whether the robot at `q` (preshape `s`) is clear of the scene;
    /// `carried` are the object's points in the palm frame when it is in the
    /// hand; `object` says what keeps off the object still to be picked
    /// ([`ObjectCheck`]: on the way to the pre-grasp the arm, by
    /// `motion_clearance` from its points, and the open hand, from its SDF
    /// model as the solve's `hand_object_clearance` at the grasp);
    /// `floor` keeps the hand, and the carried points, above that height
    /// (the pick surface is not in the grasp SDF).
    fn clear(
        &self,
        sh: &Shared,
        q: &[f64],
        s: f64,
        carried: Option<(&[Point3<f64>], f64)>,
        object: ObjectCheck,
        floor: Option<f64>,
    ) -> bool {
        let margin = sh.opts.motion_clearance;
        let mut sp = SpherePoses::default();
        if self.robot.spheres(q, s, &mut sp).is_err() {
            return false;
        }
        let bound = sh.scene.object.bound;
        // Clear of both scene SDFs by `margin`, and of the table by `table`.
        let sdf_ok = |p: &Point3<f64>, r: f64, table: f64| {
            scenes_distance(sh, p) - r >= margin && sh.scene.table.distance(p).0 - r >= table
        };
        for (i, c) in sp.centers.iter().enumerate() {
            let r = self.robot.radii()[i];
            if !sdf_ok(c, r, margin) {
                return false;
            }
            if floor.is_some_and(|z| self.robot.on_hand[i] && c.z - r < z) {
                return false;
            }
            if self.robot.on_hand[i] {
                // The open hand against the object model (its SDF: the
                // seen surface, the hidden side filled), as the solve
                // keeps it at the grasp.
                if let Some(min) = object.hand()
                    && object_model_clearance(sh, c, r) < min
                {
                    return false;
                }
            } else if object != ObjectCheck::Off
                && (c - bound.0).norm() < bound.1 + r + margin
                && sh.scene.object.points.iter().any(|p| (p - c).norm() < r + margin)
            {
                return false;
            }
        }
        if let Some((points, clearance)) = carried {
            // The carried object's points stay `clearance` more than the
            // margin off the scene SDFs, and `clearance` off the table (0
            // near the place, where it comes down to the table).
            let Ok(x) = self.robot.palm(q) else { return false };
            return points.iter().all(|p| {
                let p = x * p;
                floor.is_none_or(|z| p.z >= z) && sdf_ok(&p, clearance, 0.0)
            });
        }
        true
    }

    /// Whether every sphere of the robot at `q` (preshape `s`) keeps
    /// `motion_clearance` off both scene SDFs. The tables are not checked:
    /// this is the way down below the place pose, where a guarded descent
    /// stops as the hand touches one.
    fn clear_of_scenes(&self, sh: &Shared, q: &[f64], s: f64) -> bool {
        let mut sp = SpherePoses::default();
        if self.robot.spheres(q, s, &mut sp).is_err() {
            return false;
        }
        let margin = sh.opts.motion_clearance;
        sp.centers.iter().zip(self.robot.radii()).all(|(c, r)| scenes_distance(sh, c) - r >= margin)
    }

    /// How far the palm goes on straight down from `xp`, reached at `q`,
    /// with `valid` holding all the way: in steps of [`DESCENT_STEP`] (the
    /// last one shorter if `max` is not a multiple), each a straight palm
    /// line checked at `res`, up to `max` (metres).
    fn clear_below(&self, q: &[f64], xp: &Isometry3<f64>, max: f64, valid: &dyn Fn(&[f64]) -> bool, res: f64) -> f64 {
        let mut q = q.to_vec();
        let mut depth = 0.0;
        while max - depth > 1e-9 {
            let next = (depth + DESCENT_STEP).min(max);
            let to = Translation3::new(0.0, 0.0, -next) * xp;
            let Some(end) = self.cartesian(&q, &to, None, valid, res).and_then(|p| p.last().cloned()) else {
                break;
            };
            q = end;
            depth = next;
        }
        depth
    }

    /// The open hand's least clearance from the object model at `q`
    /// (preshape `s`): its spheres against the object's SDF (m; +∞ where
    /// there is no model or `q` is not a configuration).
    fn hand_model_clearance(&self, sh: &Shared, q: &[f64], s: f64) -> f64 {
        let mut sp = SpherePoses::default();
        if self.robot.spheres(q, s, &mut sp).is_err() {
            return f64::INFINITY;
        }
        sp.centers
            .iter()
            .enumerate()
            .filter(|&(i, _)| self.robot.on_hand[i])
            .map(|(i, c)| object_model_clearance(sh, c, self.robot.radii()[i]))
            .fold(f64::INFINITY, f64::min)
    }

    /// A straight palm path from the pose at `from` to `to` (position
    /// linear, orientation slerped) by IK every centimetre, seeded by the
    /// previous step; with `end`, the last configuration must be `end`.
    /// Each edge between them is checked every `res` radians (the motion's
    /// `edge_resolution`). None if IK fails, a joint jumps, or a
    /// configuration is not clear.
    fn cartesian(
        &self,
        from: &[f64],
        to: &Isometry3<f64>,
        end: Option<&[f64]>,
        valid: &dyn Fn(&[f64]) -> bool,
        res: f64,
    ) -> Option<Vec<Vec<f64>>> {
        let x0 = self.robot.palm(from).ok()?;
        let dist = (to.translation.vector - x0.translation.vector).norm();
        let angle = x0.rotation.angle_to(&to.rotation);
        let steps = ((dist / 0.01).max(angle / 0.05).ceil() as usize).max(1);
        let mut path = vec![from.to_vec()];
        // With a known end, the last step is the end itself.
        let ik_steps = if end.is_some() { steps - 1 } else { steps };
        for k in 1..=ik_steps {
            let t = k as f64 / steps as f64;
            let p = x0.translation.vector.lerp(&to.translation.vector, t);
            let r = x0.rotation.slerp(&to.rotation, t);
            let x = Isometry3::from_parts(Translation3::from(p), r);
            // Towards a known end, each IK seed moves its share of the way
            // from the last configuration to the end, so the arm drifts
            // along its redundancy onto the end's branch, not away from it.
            let prev = path.last()?;
            let seed: Vec<f64> = match end {
                Some(e) => prev.iter().zip(e).map(|(a, b)| a + (b - a) / (steps - k + 1) as f64).collect(),
                None => prev.clone(),
            };
            let q = self.robot.ik(&x, &seed, 3, k as u64)?;
            if max_jump(prev, &q) > 0.3 || !edge_is_valid(prev, &q, res, valid) {
                return None;
            }
            path.push(q);
        }
        if let Some(e) = end {
            let last = path.last()?;
            if max_jump(last, e) > 0.3 || !edge_is_valid(last, e, res, valid) {
                return None;
            }
            path.push(e.to_vec());
        }
        Some(path)
    }

    /// Three straight palm legs from `q_from` (palm at `from`) to `q_to`
    /// (palm at `to`): up, across and down. The crossing is `clearance`
    /// above the higher of the two ends, or higher in steps of
    /// [`CROSSING_STEP`] (at most [`CROSSING_RISE`] more) until the across
    /// leg is `crossing`-valid: taller clutter in between is passed over,
    /// not through. The up and down legs are `valid`. None for a clearance
    /// of 0 or if no height works.
    #[allow(clippy::too_many_arguments)]
    fn over_the_top(
        &self,
        q_from: &[f64],
        from: &Isometry3<f64>,
        to: &Isometry3<f64>,
        q_to: &[f64],
        clearance: f64,
        valid: &dyn Fn(&[f64]) -> bool,
        crossing: &dyn Fn(&[f64]) -> bool,
        res: f64,
    ) -> Option<Vec<Vec<f64>>> {
        if clearance <= 0.0 {
            return None;
        }
        let z0 = from.translation.z.max(to.translation.z) + clearance;
        let rises = (CROSSING_RISE / CROSSING_STEP).round() as usize;
        (0..=rises).find_map(|k| {
            let z = z0 + k as f64 * CROSSING_STEP;
            let at = |x: &Isometry3<f64>| {
                Isometry3::from_parts(Translation3::new(x.translation.x, x.translation.y, z), x.rotation)
            };
            let up = self.cartesian(q_from, &at(from), None, valid, res)?;
            let across = self.cartesian(up.last()?, &at(to), None, crossing, res)?;
            let down = self.cartesian(across.last()?, to, Some(q_to), valid, res)?;
            Some(up.into_iter().chain(across.into_iter().skip(1)).chain(down.into_iter().skip(1)).collect())
        })
    }

    /// How far the palm travels along a joint path: its translation plus
    /// [`TURN_LENGTH`] per radian it turns, summed over samples of each
    /// edge at most 0.05 rad apart (∞-norm). Infinite where the forward
    /// kinematics fails.
    fn palm_travel(&self, path: &[Vec<f64>]) -> f64 {
        let mut total = 0.0;
        let mut last: Option<Isometry3<f64>> = None;
        for w in path.windows(2) {
            let n = (max_jump(&w[0], &w[1]) / 0.05).ceil().max(1.0) as usize;
            for k in 0..=n {
                let t = k as f64 / n as f64;
                let q: Vec<f64> = w[0].iter().zip(&w[1]).map(|(a, b)| a + t * (b - a)).collect();
                let Ok(x) = self.robot.palm(&q) else { return f64::INFINITY };
                if let Some(l) = last {
                    total += (x.translation.vector - l.translation.vector).norm()
                        + TURN_LENGTH * l.rotation.angle_to(&x.rotation);
                }
                last = Some(x);
            }
        }
        total
    }

    /// A straight palm path from pose `from` to the configuration `end`:
    /// planned backwards from `end`, so it arrives exactly there.
    fn cartesian_to(
        &self,
        from: &Isometry3<f64>,
        end: &[f64],
        valid: &dyn Fn(&[f64]) -> bool,
        res: f64,
    ) -> Option<Vec<Vec<f64>>> {
        let mut path = self.cartesian(end, from, None, valid, res)?;
        path.reverse();
        Some(path)
    }

    /// The motion from `home`: to pre-grasp, approach, lift, transfer,
    /// descend, retreat; and the descent allowance below the place
    /// ([`Plan::descent_allowance`]).
    #[allow(clippy::type_complexity)]
    fn motion(
        &self,
        sh: &Shared,
        home: &[f64],
        z: &[f64],
        opts: &PlannerOptions,
    ) -> Result<std::result::Result<(Vec<Segment>, f64), String>> {
        let l = sh.layout();
        let (qg, s, qp) = (l.qg(z), l.s(z), l.qp(z));
        // Every edge, straight or searched, is checked at this resolution.
        let res = opts.motion.edge_resolution;
        let xg = self.robot.palm(qg)?;
        let xp = self.robot.palm(qp)?;
        let in_palm: Vec<Point3<f64>> = sh.scene.object.points.iter().map(|p| xg.inverse() * p).collect();
        let up = |x: &Isometry3<f64>, h: f64| {
            Isometry3::from_parts(Translation3::from(x.translation.vector + Vector3::z() * h), x.rotation)
        };
        let back = |x: &Isometry3<f64>, d: f64| x * Isometry3::translation(-d, 0.0, 0.0);
        let (lo, hi) = (self.robot.arm().lower().to_vec(), self.robot.arm().upper().to_vec());
        let support = Some(sh.scene.object.support_z);
        // The open hand never comes nearer the object model than the solve
        // lets it at the grasp (the feasibility tolerance below
        // `hand_object_clearance`, and never more than touching).
        let hand_min = opts
            .hand_object_clearance
            .is_finite()
            .then(|| opts.hand_object_clearance.min(0.0) - opts.feasibility_tolerance);
        let free = |q: &[f64]| self.clear(sh, q, s, None, ObjectCheck::Off, support);
        let carrying = |q: &[f64]| self.clear(sh, q, s, Some((&in_palm, 0.0)), ObjectCheck::Off, None);
        let released = |q: &[f64]| self.clear(sh, q, s, None, ObjectCheck::Off, None);
        // On the transfer the hand and the object stay above the lower of
        // the pick surface and the table: the grasp SDF leaves the pick
        // surface out, and a joint-space path could otherwise pass through it.
        let floor = Some(sh.scene.object.support_z.min(sh.scene.table.z));
        let transferring = |q: &[f64]| self.clear(sh, q, s, Some((&in_palm, 0.0)), ObjectCheck::Off, floor);

        let mut paths: Vec<(&str, bool, bool, Vec<Vec<f64>>)> = Vec::new();
        // Pre-grasp by IK, reached by RRT-Connect with the object as an obstacle.
        let pre = back(&xg, opts.pregrasp_distance);
        // Backwards from the grasp, else from the solved pre-grasp (a little farther out).
        let approach =
            self.cartesian_to(&pre, qg, &free, res).or_else(|| self.cartesian(l.qpg(z), &xg, Some(qg), &free, res));
        let Some(approach) = approach else {
            return Ok(Err("approach: no straight, reachable, collision-free approach to the grasp".into()));
        };
        let q_pre = approach[0].clone();
        // On the way there the open hand keeps `motion_clearance` off the
        // object model, as the arm keeps it off the object's points: no
        // less than at the pre-grasp itself, where that is nearer (the
        // approach starts there), and never less than `hand_min`.
        let path_min = hand_min.map(|m| opts.motion_clearance.min(self.hand_model_clearance(sh, &q_pre, s)).max(m));
        let to_pregrasp = |q: &[f64]| self.clear(sh, q, s, None, ObjectCheck::Robot(path_min), support);
        match crate::motion::plan(home, &q_pre, &lo, &hi, &to_pregrasp, &opts.motion)? {
            Ok(p) => paths.push(("to_pregrasp", false, false, p)),
            Err(e) => return Ok(Err(format!("to_pregrasp: {e}"))),
        }
        paths.push(("approach", false, true, approach));
        // Lift straight up, carrying.
        let lifted = up(&xg, opts.lift_height);
        let Some(lift) = self.cartesian(qg, &lifted, None, &carrying, res) else {
            return Ok(Err("lift: no straight, reachable, collision-free lift".into()));
        };
        let q_lift = lift.last().cloned().unwrap_or_else(|| qg.to_vec());
        paths.push(("lift", true, true, lift));
        // Descend is planned backwards from the place: pre-place above it.
        let preplace = up(&xp, opts.lift_height);
        let descend = self
            .cartesian_to(&preplace, qp, &carrying, res)
            .or_else(|| self.cartesian(l.qpp(z), &xp, Some(qp), &carrying, res));
        let Some(mut descend) = descend else {
            return Ok(Err("descend: no straight, reachable, collision-free descent to the place".into()));
        };
        let q_preplace = descend[0].clone();
        // Transfer: first up to `transfer_clearance` above the higher of
        // lift and pre-place, across, and down to the pre-place (once).
        // Else, under each check in turn, most demanding first: one
        // straight palm path; else that path onto the lift's IK branch,
        // with the descent re-planned from it; else RRT-Connect. The checks
        // are the carried object level (within `carry_tilt`, where that is
        // set) and `carry_clearance` off the scene (`crossing`), so that an
        // object a little off in the hand does not clip the clutter it
        // passes; then level only, then clear only, then neither. Within
        // CARRY_RAMP (horizontally) of the lift or the pre-place the margin
        // falls to 0: the object rises from and comes down beside its
        // neighbours there. A searched transfer is searched again to the
        // pre-place on the lift's branch (below).
        let ends = [lifted.translation.vector, preplace.translation.vector];
        let crossing = |q: &[f64]| {
            let Ok(x) = self.robot.palm(q) else { return false };
            let d = ends.iter().map(|e| (x.translation.vector - e).xy().norm()).fold(f64::INFINITY, f64::min);
            let margin = opts.carry_clearance * (d / CARRY_RAMP).min(1.0);
            self.clear(sh, q, s, Some((&in_palm, margin)), ObjectCheck::Off, floor)
        };
        // The carried object's tilt from upright (its up axis was world z
        // at the grasp); the transfer keeps it within `carry_tilt`, or the
        // place's own tilt if that is more, where it can.
        let tilt = |x: &Isometry3<f64>| (x.rotation * xg.rotation.inverse() * Vector3::z()).z.clamp(-1.0, 1.0).acos();
        let max_tilt = opts.carry_tilt.max(tilt(&xp) + 1e-3);
        let level = |q: &[f64]| self.robot.palm(q).is_ok_and(|x| tilt(&x) <= max_tilt);
        let level_crossing = |q: &[f64]| level(q) && crossing(q);
        let level_transferring = |q: &[f64]| level(q) && transferring(q);
        let limit_tilt = max_tilt < std::f64::consts::PI;
        let (over, across): (&dyn Fn(&[f64]) -> bool, &dyn Fn(&[f64]) -> bool) =
            if limit_tilt { (&level_transferring, &level_crossing) } else { (&transferring, &crossing) };
        let mut transfer = self
            .over_the_top(&q_lift, &lifted, &preplace, &q_preplace, opts.transfer_clearance, over, across, res)
            .map(|p| (false, p));
        // The descent to the place, planned again from another pre-place
        // configuration `top` (the same palm pose on another IK branch).
        let descent_from = |top: &[f64]| {
            self.robot.ik_exact(&xp, top).and_then(|q_end| self.cartesian(top, &xp, Some(&q_end), &carrying, res))
        };
        let mut why = String::new();
        // The check a searched (RRT-Connect) transfer met.
        let mut searched: Option<&dyn Fn(&[f64]) -> bool> = None;
        // Most demanding first; a check the option turns off is not tried
        // twice.
        let mut checks: Vec<&dyn Fn(&[f64]) -> bool> = Vec::new();
        if limit_tilt && opts.carry_clearance > 0.0 {
            checks.push(&level_crossing);
        }
        if limit_tilt {
            checks.push(&level_transferring);
        }
        if opts.carry_clearance > 0.0 {
            checks.push(&crossing);
        }
        checks.push(&transferring);
        for valid in checks {
            if transfer.is_some() {
                break;
            }
            transfer = self.cartesian(&q_lift, &preplace, Some(&q_preplace), valid, res).map(|p| (true, p));
            // The same line, but onto the lift's branch of the redundant
            // arm's IK, the descent re-planned from where it arrives: the
            // solve's place configuration may lie on a branch no level
            // path reaches.
            if transfer.is_none()
                && let Some(line) = self.cartesian(&q_lift, &preplace, None, valid, res)
                && let Some(top) = line.last()
                && let Some(down) = descent_from(top)
            {
                descend = down;
                transfer = Some((true, line));
            }
            if transfer.is_none() {
                match crate::motion::plan(&q_lift, &q_preplace, &lo, &hi, valid, &opts.motion)? {
                    Ok(p) => {
                        transfer = Some((false, p));
                        searched = Some(valid);
                    }
                    Err(e) => why = e.to_string(),
                }
            }
        }
        // A searched transfer between configurations on far branches of
        // the arm's IK (the wrist flipped, say) swings the palm and the
        // object it carries round: also search to the pre-place found on
        // the lift's branch (IK followed along the straight palm line,
        // unchecked; else IK seeded at the lift, which may restart onto
        // another branch), under the check the first search met, the
        // descent re-planned from there, and keep the path whose palm
        // travels less.
        if let (Some(valid), Some((false, path))) = (searched, &transfer)
            && let Some(q_top) = self
                .cartesian(&q_lift, &preplace, None, &|_: &[f64]| true, res)
                .and_then(|line| self.robot.ik_exact(&preplace, line.last()?))
                .or_else(|| self.robot.ik(&preplace, &q_lift, 8, 1).and_then(|q| self.robot.ik_exact(&preplace, &q)))
            && max_jump(&q_top, &q_preplace) > 1e-6
            && let Some(down) = descent_from(&q_top)
            && let Ok(other) = crate::motion::plan(&q_lift, &q_top, &lo, &hi, valid, &opts.motion)?
            && self.palm_travel(&other) < self.palm_travel(path)
        {
            descend = down;
            transfer = Some((false, other));
        }
        match transfer {
            Some((cartesian, p)) => paths.push(("transfer", true, cartesian, p)),
            None => return Ok(Err(format!("transfer: {why}"))),
        }
        let q_place = descend.last().cloned().unwrap_or_else(|| qp.to_vec());
        paths.push(("descend", true, true, descend));
        let Some(retreat) = self.cartesian(&q_place, &back(&xp, opts.retreat_distance), None, &released, res) else {
            return Ok(Err("retreat: no straight, reachable, collision-free retreat".into()));
        };
        paths.push(("retreat", false, true, retreat));
        // Below the place: how far a guarded descent may go on, the arm and
        // the hand clear of the clutter (the object, held higher than
        // planned, sets down later; the tables stop the hand themselves).
        let below = |q: &[f64]| self.clear_of_scenes(sh, q, s);
        let allowance = self.clear_below(&q_place, &xp, opts.descent_allowance, &below, res);

        let n = self.robot.dof();
        let (v, a) = (vec![opts.max_velocity; n], vec![opts.max_acceleration; n]);
        let mut t0 = 0.0;
        let mut out = Vec::new();
        for (name, carrying, cartesian, path) in paths {
            let timed = time_parametrize(&path, &v, &a)?;
            let times: Vec<f64> = timed.times.iter().map(|t| t + t0).collect();
            t0 = times.last().copied().unwrap_or(t0);
            let waypoints = match (cartesian, path.first(), path.last()) {
                (true, Some(a), Some(b)) => vec![a.clone(), b.clone()],
                _ => path,
            };
            out.push(Segment {
                name: name.to_string(),
                carrying,
                cartesian,
                waypoints,
                times,
                positions: timed.positions,
            });
        }
        Ok(Ok((out, allowance)))
    }
}

/// How far `p` is from the nearer of the place and pick scenes (their SDFs; m).
fn scenes_distance(sh: &Shared, p: &Point3<f64>) -> f64 {
    let o = &sh.scene.options;
    scene::scene_distance(sh.scene.place_sdf.as_ref(), p, o)
        .0
        .min(scene::scene_distance(sh.scene.grasp_sdf.as_ref(), p, o).0)
}

/// How far a sphere at `c` of radius `r` is from the object model (its
/// SDF: the seen surface, the hidden side filled; m, negative inside).
fn object_model_clearance(sh: &Shared, c: &Point3<f64>, r: f64) -> f64 {
    scene::scene_distance(sh.scene.object_sdf.as_ref(), c, &sh.scene.options).0 - r
}

/// What of the robot a motion check keeps off the object still to be
/// picked (the pick scene's SDF leaves the object out).
#[derive(Clone, Copy, Debug, PartialEq)]
enum ObjectCheck {
    /// Nothing: the approach, which ends touching it (jpp-sim's approach
    /// is force-guarded, and a straight approach checked against the
    /// object model cost plans that placed), and every motion after the grasp.
    Off,
    /// The arm's spheres `motion_clearance` off the object's points, and
    /// the open hand's at least this far (metres; None: unchecked) from the
    /// object model: the way to the pre-grasp.
    Robot(Option<f64>),
}

impl ObjectCheck {
    /// The hand's least clearance from the object model, if checked.
    fn hand(self) -> Option<f64> {
        match self {
            ObjectCheck::Off => None,
            ObjectCheck::Robot(m) => m,
        }
    }
}

/// Candidate points, best first: those meeting every constraint (within
/// `tol`) before the rest, each group by objective; ties keep their order.
fn rank(problem: &Problem, zs: Vec<Vec<f64>>, tol: f64) -> Vec<Vec<f64>> {
    let mut scored: Vec<Solved> = zs.into_par_iter().map(|z| rescore(problem, z)).collect();
    scored.sort_by(|a, b| (a.violation > tol).cmp(&(b.violation > tol)).then(a.objective.total_cmp(&b.objective)));
    scored.into_iter().map(|s| s.z).collect()
}

/// Feasible first, by objective; then the rest, least violating first.
fn sort_solved(solved: &mut [Solved], tol: f64) {
    solved.sort_by(|a, b| {
        (a.violation > tol).cmp(&(b.violation > tol)).then(if a.violation > tol {
            a.violation.total_cmp(&b.violation)
        } else {
            a.objective.total_cmp(&b.objective)
        })
    });
}

/// `z` scored on `problem` (objective, worst violation).
fn rescore(problem: &Problem, z: Vec<f64>) -> Solved {
    let mut grad = vec![0.0; z.len()];
    let objective = problem.eval_cost(&z, &mut grad).ok().filter(|f| f.is_finite()).unwrap_or(f64::INFINITY);
    let violation = margins(problem, &z).map(|m| worst(&m)).unwrap_or(f64::INFINITY);
    Solved { z, objective, violation }
}

/// Largest joint difference.
fn max_jump(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

fn no_place_reason(grasps: usize) -> String {
    format!("no collision-free placement on the table is reachable with any of the {grasps} best grasps")
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    /// The arm's configuration with the palm `z` high over the Pack test
    /// scene's object, pointing down (its x axis), the fingers spread
    /// along x, clear of the box beside the object at x > 0.55.
    fn palm_down_over_the_object(sh: &Shared, z: f64) -> Vec<f64> {
        let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
        let down = yaw * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
        let palm = Isometry3::from_parts(Translation3::new(0.5, -0.4, z), down);
        sh.robot.ik(&palm, &sh.robot.home, 8, 1).unwrap()
    }

    /// The motion's check keeps the open hand off the object still to be
    /// picked (the pick scene's SDF leaves it out): over the test box
    /// (17.5 cm tall), a top grasp's palm 24 cm up has its open fingers
    /// (they reach 18 cm below the palm) inside the box, up to 5 cm deep by
    /// the object's SDF; that is clear for the approach's check and those
    /// after the grasp, not for the way to the pre-grasp. 30 cm higher it
    /// is clear for all.
    #[test]
    fn the_way_to_the_pregrasp_keeps_the_open_hand_off_the_object() {
        let sh = problem::tests::shared(&Task::Pack);
        let planner = Planner::new(sh.robot.clone(), sh.model.clone());
        let at = |z: f64| palm_down_over_the_object(&sh, z);
        let clear = |q: &[f64], check| planner.clear(&sh, q, 0.5, None, check, None);
        let (inside, above) = (at(0.24), at(0.54));
        assert!(clear(&inside, ObjectCheck::Off), "the fingers in the object are clear of the rest of the scene");
        assert!(clear(&inside, ObjectCheck::Robot(None)), "an unchecked hand is not checked");
        assert!(!clear(&inside, ObjectCheck::Robot(Some(-1e-3))));
        for check in [ObjectCheck::Off, ObjectCheck::Robot(Some(-1e-3))] {
            assert!(clear(&above, check), "{check:?}");
        }
    }

    /// The way down below a place pose: over the Pack test scene's 12 cm
    /// place box, the palm pointing down, the hand comes down onto the
    /// box's top. A scan in 1 mm steps (IK followed down, every
    /// configuration checked) finds where it first meets the box;
    /// `clear_below` stops within a step of there, never past it, and
    /// where the box is farther below than the allowance, goes the whole
    /// allowance.
    #[test]
    fn the_way_down_below_the_place_stops_where_a_brute_force_scan_meets_the_clutter() {
        let sh = problem::tests::shared(&Task::Pack);
        let planner = Planner::new(sh.robot.clone(), sh.model.clone());
        let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
        let down = yaw * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
        let palm = |z: f64| Isometry3::from_parts(Translation3::new(0.45, 0.4, z), down);
        let valid = |q: &[f64]| planner.clear_of_scenes(&sh, q, 0.5);
        let res = PlannerOptions::default().motion.edge_resolution;
        let top = 0.45;
        let q0 = sh.robot.ik(&palm(top), &sh.robot.home, 8, 1).unwrap();
        assert!(valid(&q0), "the hand is clear 45 cm up");
        // The scan: the first depth (mm) at which the hand is not clear.
        let mut q = q0.clone();
        let met = (1..=400)
            .find(|&mm| {
                q = sh.robot.ik(&palm(top - mm as f64 * 1e-3), &q, 3, 1).unwrap();
                !valid(&q)
            })
            .map(|mm| mm as f64 * 1e-3)
            .expect("the hand meets the box");
        // The fingers reach 18 cm below the palm, the box's top is 12 cm up.
        assert!(met > 0.1 && met < 0.3, "met the box {met:.3} m down");
        let d = planner.clear_below(&q0, &palm(top), 0.4, &valid, res);
        assert!(
            d < met && d > met - DESCENT_STEP - 2e-3,
            "cleared {d:.4} m where the scan met the box {met:.4} m down"
        );
        assert!((d / DESCENT_STEP).fract().min(1.0 - (d / DESCENT_STEP).fract()) < 1e-6, "{d} is not in whole steps");
        // Short of the box the whole allowance (not a multiple of the step).
        let short = met - 0.03;
        let q1 = sh.robot.ik(&palm(top - short), &q0, 8, 1).unwrap();
        assert_eq!(planner.clear_below(&q1, &palm(top - short), 0.0123, &valid, res), 0.0123);
        // Nothing asked, nothing checked.
        assert_eq!(planner.clear_below(&q0, &palm(top), 0.0, &|_: &[f64]| false, res), 0.0);
    }

    /// The hand's clearance from the object model, which sets how near the
    /// way to the pre-grasp may come, is the one `clear` tests against:
    /// a configuration is clear with a minimum just under it and not just
    /// over it. And the model holds the seen surface, so the clearance is
    /// no more than the spheres' from the seen points (by brute force),
    /// give or take a voxel of the object's SDF.
    #[test]
    fn the_hands_clearance_from_the_object_model_is_the_one_the_check_tests() {
        let sh = problem::tests::shared(&Task::Pack);
        let planner = Planner::new(sh.robot.clone(), sh.model.clone());
        let voxel = sh.scene.options.object_voxel;
        let mut sp = SpherePoses::default();
        let mut last: Option<f64> = None;
        for z in [0.54, 0.45, 0.38, 0.32, 0.28, 0.24] {
            let q = palm_down_over_the_object(&sh, z);
            let c = planner.hand_model_clearance(&sh, &q, 0.5);
            let clear = |min: f64| planner.clear(&sh, &q, 0.5, None, ObjectCheck::Robot(Some(min)), None);
            assert!(clear(c - 1e-9) && !clear(c + 1e-6), "z {z}: clearance {c}");
            sh.robot.spheres(&q, 0.5, &mut sp).unwrap();
            let seen = (0..sp.centers.len())
                .filter(|&i| sh.robot.on_hand[i])
                .map(|i| {
                    let c = sp.centers[i];
                    let r = sh.robot.radii()[i];
                    sh.scene.object.points.iter().map(|p| (p - c).norm()).fold(f64::INFINITY, f64::min) - r
                })
                .fold(f64::INFINITY, f64::min);
            assert!(c <= seen + voxel, "z {z}: model {c:.4} m, seen points {seen:.4} m");
            // Lower, nearer (within the truncation the field is a distance).
            if let Some(above) = last
                && c < sh.scene.options.truncation
            {
                assert!(c <= above + 1e-9, "z {z}: {c} below {above}");
            }
            last = Some(c);
        }
        assert!(last.is_some_and(|c| c < 0.0), "the lowest hand is in the object: {last:?}");
    }
}
