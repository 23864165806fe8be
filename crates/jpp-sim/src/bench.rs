//! The paper's experiments in simulation (Sec. V): suites of trials
//! generated from seeds with held-out objects, each planned by every
//! planner from the clouds the cameras see, executed in physics and judged.
//!
//! - `unreachable-target`: 10 objects, 4–7 clutter objects on the place
//!   table, the target at the table's far corner, beyond the arm's reach
//!   from above; target-pose cost (Eq. 6).
//! - `clutter-pack`: the object picked from among 3 others and packed next
//!   to a cluster of 3–4 objects; packing cost (Eq. 7). Joint and
//!   sequential, as in the paper (its sampler could not grasp in clutter).
//! - `inline`: 4 cups (held-out cylinders) placed one after another on a line (Eq. 9); the
//!   place scene's SDF is updated with each planned placement, not rebuilt.
//! - `stack`: 5 blocks stacked in SE(3), as low as possible (Eq. 8), the
//!   same way.
//!
//! A step's likelihood is the task's G at the pose the object came to rest
//! in (Eq. 6 and 9: `exp(−α H)`; Eq. 7: `exp(−α ΔH)`, the growth of the
//! bounding box, so 1 means none), and 0 when the step failed.

use std::time::Instant;

use jpp_core::planner::{
    PlaceCost, Plan, PlanStatus, Planner, PlannerKind, PlannerOptions, PoseGradient, SceneModel, Task,
};
use nalgebra::{Isometry3, Point3};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::arm::ArmModel;
use crate::bridge::{exec_plan, observe};
use crate::exec::{ExecOutcome, Thresholds, execute};
use crate::hand::HandModel;
use crate::object::{ObjectSpec, Split, in_split, standard_library};
use crate::pose::Pose;
use crate::scene::{Scene, SceneConfig, default_tables, place_random};
use crate::world::SimParams;
use crate::{Error, Result};

/// One of the paper's experiments.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Suite {
    /// Place at a target the arm cannot reach.
    UnreachableTarget,
    /// Pick from clutter, pack next to a cluster.
    ClutterPack,
    /// Four cups on a line.
    Inline,
    /// Five blocks stacked.
    Stack,
}

impl Suite {
    /// Every suite.
    pub const ALL: [Suite; 4] = [Suite::UnreachableTarget, Suite::ClutterPack, Suite::Inline, Suite::Stack];

    /// `unreachable-target`, `clutter-pack`, `inline`, `stack`.
    pub fn name(self) -> &'static str {
        match self {
            Suite::UnreachableTarget => "unreachable-target",
            Suite::ClutterPack => "clutter-pack",
            Suite::Inline => "inline",
            Suite::Stack => "stack",
        }
    }

    /// The suite of a name.
    pub fn parse(name: &str) -> Result<Self> {
        Suite::ALL.into_iter().find(|s| s.name() == name).ok_or_else(|| {
            Error::Invalid(format!(
                "unknown suite {name:?}: expected unreachable-target, clutter-pack, inline or stack"
            ))
        })
    }

    /// Trials of a full run (the paper's 30 and 16; 3 sequences each for
    /// the qualitative tasks).
    pub fn default_trials(self) -> usize {
        match self {
            Suite::UnreachableTarget => 30,
            Suite::ClutterPack => 16,
            Suite::Inline | Suite::Stack => 3,
        }
    }

    /// The planners compared on it. The two suites with targets also run
    /// the sequential baseline given the joint planner's compute
    /// ([`Contender::SequentialMatched`]), so that the lead is measured at
    /// equal compute on every run of `jpp bench`.
    pub fn planners(self) -> &'static [Contender] {
        use Contender::{Planner, SequentialMatched};
        match self {
            Suite::UnreachableTarget => &[
                Planner(PlannerKind::Joint),
                Planner(PlannerKind::Sequential),
                SequentialMatched,
                Planner(PlannerKind::Sampling),
            ],
            Suite::ClutterPack => &[Planner(PlannerKind::Joint), Planner(PlannerKind::Sequential), SequentialMatched],
            Suite::Inline | Suite::Stack => {
                &[Planner(PlannerKind::Joint), Planner(PlannerKind::Sequential), Planner(PlannerKind::Sampling)]
            }
        }
    }
}

/// Grasp starts of [`Contender::SequentialMatched`].
pub const MATCHED_GRASP_STARTS: usize = 5;

/// A planner as the benchmark runs it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Contender {
    /// One of jpp's planners with the benchmark's options.
    Planner(PlannerKind),
    /// The sequential planner with [`MATCHED_GRASP_STARTS`] grasp starts
    /// where the default is 3: 5 grasp and 10 placement solves, 15 local
    /// solves against the joint planner's 16 (3 grasp, 6 placement, 7
    /// joint; `PlannerOptions::max_local_solves`, ARCHITECTURE.md), about
    /// its plan time. It tells whether the joint planner's lead is its
    /// extra compute.
    SequentialMatched,
}

impl Contender {
    /// The planner it runs.
    pub fn kind(self) -> PlannerKind {
        match self {
            Contender::Planner(k) => k,
            Contender::SequentialMatched => PlannerKind::Sequential,
        }
    }

    /// Its name in the records and the report: the planner's, or
    /// `sequential-matched`.
    pub fn name(self) -> &'static str {
        match self {
            Contender::Planner(k) => k.name(),
            Contender::SequentialMatched => "sequential-matched",
        }
    }

    /// The options it plans with, from the benchmark's.
    pub fn options(self, base: &PlannerOptions) -> PlannerOptions {
        let mut o = base.clone();
        if self == Contender::SequentialMatched {
            o.grasp_starts = MATCHED_GRASP_STARTS;
        }
        o
    }
}

impl std::str::FromStr for Contender {
    type Err = Error;
    /// A planner's name (`joint`, `sequential`, `sampling`) or
    /// `sequential-matched`.
    fn from_str(s: &str) -> Result<Self> {
        if s == Contender::SequentialMatched.name() {
            return Ok(Contender::SequentialMatched);
        }
        s.parse::<PlannerKind>().map(Contender::Planner).map_err(|e| {
            Error::Invalid(format!("{e}, or sequential-matched (the benchmark's compute-matched baseline)"))
        })
    }
}

impl From<PlannerKind> for Contender {
    fn from(k: PlannerKind) -> Self {
        Contender::Planner(k)
    }
}

/// One pick and place of a trial.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StepRecord {
    /// Library name of the object moved.
    pub object: String,
    /// The plan's status (`success`, `infeasible`, …).
    pub plan_status: String,
    /// Whether the grasp held in physics (false when there was no plan).
    pub grasp_success: bool,
    /// Whether the placement succeeded in physics (the whole step).
    pub place_success: bool,
    /// The task likelihood at the executed pose (0 on failure).
    pub likelihood: f64,
    /// The same likelihood at the planned pose (0 without a plan).
    pub planned_likelihood: f64,
    /// The planner's predicted grasp probability (NaN where it rated no
    /// grasp; JSON writes that as null, and null reads back as NaN).
    #[serde(deserialize_with = "nan_if_null")]
    pub grasp_probability: f64,
    /// Why the step failed (empty on success).
    pub failure: String,
    /// How far the object moved in the hand between the lift and the end
    /// of the transfer (metres; None if it got no further than the grasp).
    pub in_hand_shift: Option<f64>,
    /// How far the object's frame sat, after the lift, from where the plan
    /// put it in the palm (metres; the closing fingers and the lift move
    /// it). The frame's origin is the library object's base centre, not
    /// its centre: an object tipped in the hand moves the two differently.
    #[serde(default)]
    pub grasp_offset: Option<f64>,
    /// How far the object was from its planned position just before the
    /// fingers opened (metres; the carry, before the release).
    #[serde(default)]
    pub release_error: Option<f64>,
    /// Where the object's true centre of mass sat in the frame of the
    /// planned grasp palm (metres; x along the approach), at the object's
    /// pose before the grasp: how far off centre the plan grasped it.
    /// None without a plan (or where it is not a number).
    #[serde(default)]
    pub com_in_palm: Option<[f64; 3]>,
    /// The clearance the plan kept between the placed object and the place
    /// clutter in the planner's SDF (metres; `Plan::object_clearance`: the
    /// options' own, or the narrower fallback where none kept it). None
    /// without a plan.
    #[serde(default)]
    pub object_clearance: Option<f64>,
    /// How far below the place pose the plan checked the arm's way down
    /// (metres; `Plan::descent_allowance`, which the executor's guarded
    /// descent goes no farther than). None without a plan.
    #[serde(default)]
    pub descent_allowance: Option<f64>,
    /// Plan time per stage (seconds): sdf, priors, solve, motion, total.
    pub plan_seconds: [f64; 5],
}

impl StepRecord {
    /// A step the planner refused with an error (clouds it cannot use):
    /// `plan_status` `error`, the error as its failure, nothing executed.
    fn refused(object: &str, e: &jpp_core::Error, start: Instant) -> Self {
        Self {
            object: object.into(),
            plan_status: "error".into(),
            grasp_success: false,
            place_success: false,
            likelihood: 0.0,
            planned_likelihood: 0.0,
            grasp_probability: f64::NAN,
            failure: format!("no plan (error): {e}"),
            in_hand_shift: None,
            grasp_offset: None,
            release_error: None,
            com_in_palm: None,
            object_clearance: None,
            descent_allowance: None,
            plan_seconds: [0.0, 0.0, 0.0, 0.0, start.elapsed().as_secs_f64()],
        }
    }
}

/// A number, or NaN for null: what serde_json writes for a NaN, read back.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// A trial: one scene, one planner, one or more steps.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrialRecord {
    /// Suite name.
    pub suite: String,
    /// Trial index.
    pub trial: usize,
    /// Seed of its scene and cameras.
    pub seed: u64,
    /// Planner name.
    pub planner: String,
    /// Seed of the planner's own random choices (`PlannerOptions::seed`):
    /// the same scene planned with another seed can end otherwise.
    #[serde(default)]
    pub planner_seed: u64,
    /// Clutter objects on the place table at the start.
    pub place_clutter: usize,
    /// The steps, in order (a sequence stops at the first failed step).
    pub steps: Vec<StepRecord>,
    /// Steps the trial asks for (the suite's sequence: 4 cups, 5 blocks,
    /// else 1); those after a failed step were not attempted and count as
    /// failed. 0 in records written before it was kept: see
    /// [`TrialRecord::steps_asked`].
    #[serde(default)]
    pub sequence: usize,
}

impl TrialRecord {
    /// Steps the trial asks for: [`sequence`](Self::sequence), or for an
    /// older record the steps it holds.
    pub fn steps_asked(&self) -> usize {
        self.sequence.max(self.steps.len())
    }
}

/// The targets of `unreachable-target` and `clutter-pack` (no lying
/// capsules, no balls): 10 held-out objects, or from the training split
/// every object of the kind.
fn target_objects(split: Split) -> Result<Vec<ObjectSpec>> {
    suite_objects(split, |o| !o.is_rotation_invariant() && !o.name.contains("capsule"), 10)
}

fn no_objects(what: &str) -> Error {
    Error::Invalid(format!("the object set has no {what}"))
}

/// The suite's objects of a kind: the first `n` of the held-out split (the
/// benchmark's), or every one of the training split (for collecting data
/// the grasp networks may be trained on), at least `n`.
fn suite_objects(split: Split, filter: impl Fn(&ObjectSpec) -> bool, n: usize) -> Result<Vec<ObjectSpec>> {
    let all = in_split(&standard_library(), split).into_iter().filter(filter);
    let v: Vec<ObjectSpec> = match split {
        Split::Test => all.take(n).collect(),
        Split::Train => all.collect(),
    };
    if v.len() < n {
        return Err(Error::Invalid(format!("the {split:?} split has only {} objects of the kind needed", v.len())));
    }
    Ok(v)
}

/// `n` objects of a kind for one trial (the cups of `inline`, the blocks
/// of `stack`): the first `n` of the held-out split, the same in every
/// trial (the benchmark's; `rng` untouched), or `n` different ones drawn
/// by `rng` from the training split.
fn draw_objects(
    split: Split,
    filter: impl Fn(&ObjectSpec) -> bool,
    n: usize,
    rng: &mut Xoshiro256PlusPlus,
) -> Result<Vec<ObjectSpec>> {
    let mut pool = suite_objects(split, filter, n)?;
    if split == Split::Test {
        return Ok(pool);
    }
    Ok((0..n).map(|_| pool.swap_remove(rng.random_range(0..pool.len()))).collect())
}

/// Places `objects` on `table` at random, clutter ids `prefix_k`, restricted
/// to a `size` square around `centre` when given (the square moved onto
/// the table where it would reach past an edge).
fn scatter(
    scene: &mut Scene,
    rng: &mut Xoshiro256PlusPlus,
    table: &str,
    objects: &[ObjectSpec],
    prefix: &str,
    region: Option<([f64; 2], f64)>,
    min_gap: f64,
) -> Result<()> {
    let cfg = SceneConfig { min_gap, ..SceneConfig::default() };
    let i =
        scene.tables.iter().position(|t| t.name == table).ok_or_else(|| Error::Invalid(format!("no table {table}")))?;
    let real = scene.tables[i].clone();
    if let Some((centre, size)) = region {
        // The square, no larger than the table and moved onto it where it
        // would reach past an edge (one that reaches no farther, to within
        // rounding, stays exactly where it was).
        for (a, c) in centre.into_iter().enumerate() {
            let half = size.min(real.size[a]) / 2.0;
            let (lo, hi) = (real.centre[a] - real.size[a] / 2.0, real.centre[a] + real.size[a] / 2.0);
            scene.tables[i].centre[a] = if c - half < lo - 1e-12 {
                lo + half
            } else if c + half > hi + 1e-12 {
                hi - half
            } else {
                c
            };
            scene.tables[i].size[a] = 2.0 * half;
        }
    }
    let out = objects
        .iter()
        .enumerate()
        .try_for_each(|(k, o)| place_random(scene, rng, &cfg, &format!("{prefix}{k}"), table, o.clone()));
    scene.tables[i] = real;
    out
}

/// The scene of trial `k` and its steps (object id, task), objects from
/// the held-out split. Random draws that do not fit on the tables are
/// redrawn (deterministically).
pub fn trial_scene(suite: Suite, k: usize, seed: u64) -> Result<(Scene, Vec<(String, Task)>)> {
    trial_scene_in(suite, k, seed, Split::Test)
}

/// [`trial_scene`] with the objects from `split`: `Split::Train` gives the
/// suites' scenes with objects the grasp networks may be trained on (every
/// object of the kind, where the benchmark takes the first few held-out).
pub fn trial_scene_in(suite: Suite, k: usize, seed: u64, split: Split) -> Result<(Scene, Vec<(String, Task)>)> {
    trial_scene_with(suite, k, seed, split, 0)
}

/// The most [`trial_scene_with`] adds. The densest sweep measured used 3
/// (7–10 objects); with 8, 10 of the 60 trials of seeds 1 and 2026 still
/// find room on the table (the others answer that there is no free spot),
/// and more would fit almost none.
pub const MAX_EXTRA_PLACE_CLUTTER: usize = 8;

/// [`trial_scene_in`] with `extra_place_clutter` more clutter objects on
/// the place table than `unreachable-target`'s own 4–7: the benchmark's
/// scenes made denser, to measure how the planners' difference depends on
/// the clutter (the paper's Fig. 12). 0 gives the benchmark's scenes
/// exactly. `inline` and `stack` have no place clutter and ignore it.
/// `clutter-pack` refuses more than 0: its cluster of 3–4 already takes a
/// square of up to 35 cm of the 50 cm table in some scenes, and a larger
/// one would fill the table rather than a corner of it (with 3 more, 20
/// redraws do not always find room).
pub fn trial_scene_with(
    suite: Suite,
    k: usize,
    seed: u64,
    split: Split,
    extra_place_clutter: usize,
) -> Result<(Scene, Vec<(String, Task)>)> {
    if extra_place_clutter > MAX_EXTRA_PLACE_CLUTTER {
        return Err(Error::Invalid(format!(
            "extra place clutter {extra_place_clutter}: at most {MAX_EXTRA_PLACE_CLUTTER} more objects fit the \
             place table"
        )));
    }
    if suite == Suite::ClutterPack && extra_place_clutter > 0 {
        return Err(Error::Invalid(format!(
            "clutter-pack takes no extra place clutter (asked for {extra_place_clutter}): its cluster would fill \
             the place table rather than a corner of it"
        )));
    }
    let mut last = None;
    for attempt in 0..20u64 {
        match try_scene(suite, k, seed ^ (attempt << 48), attempt as f64, split, extra_place_clutter) {
            Ok(s) => return Ok(s),
            Err(e) => last = Some(e),
        }
    }
    Err(last.unwrap_or_else(|| Error::Invalid("no scene".into())))
}

fn try_scene(
    suite: Suite,
    k: usize,
    seed: u64,
    attempt: f64,
    split: Split,
    extra: usize,
) -> Result<(Scene, Vec<(String, Task)>)> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ (k as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
    let mut scene = Scene { robot_base: Pose::default(), tables: default_tables(), objects: vec![], target: None };
    let library = in_split(&standard_library(), split);
    // Clutter that stays put: no balls, no lying capsules (they roll away when touched).
    let clutter: Vec<ObjectSpec> =
        library.iter().filter(|o| !o.is_rotation_invariant() && !o.name.contains("capsule")).cloned().collect();
    if clutter.is_empty() {
        return Err(no_objects("clutter"));
    }
    let pick = |rng: &mut Xoshiro256PlusPlus, n: usize| -> Vec<ObjectSpec> {
        (0..n).map(|_| clutter[rng.random_range(0..clutter.len())].clone()).collect()
    };
    let cfg = SceneConfig::default();
    let steps = match suite {
        Suite::UnreachableTarget => {
            let objects = target_objects(split)?;
            let target = objects[k % objects.len()].clone();
            place_random(&mut scene, &mut rng, &cfg, "target", "pick", target)?;
            let n = 4 + k % 4 + extra;
            let c = pick(&mut rng, n);
            scatter(&mut scene, &mut rng, "place", &c, "place_clutter_", None, cfg.min_gap)?;
            // The far corner of the place table, at the object's centroid height.
            let z = scene.objects[0].object.height() / 2.0;
            vec![(
                "target".to_string(),
                Task::Target { position: Point3::new(0.75, 0.6, z), yaw: 0.0, yaw_weight: 0.0 },
            )]
        }
        Suite::ClutterPack => {
            let objects = target_objects(split)?;
            let target = objects[k % objects.len()].clone();
            place_random(&mut scene, &mut rng, &cfg, "target", "pick", target)?;
            let c = pick(&mut rng, 3);
            scatter(&mut scene, &mut rng, "pick", &c, "pick_clutter_", None, cfg.min_gap)?;
            // A cluster in one corner of the place table.
            let n = 3 + k % 2;
            let c = pick(&mut rng, n);
            // (A cluster that does not fit is redrawn in a slightly larger
            // square, moved towards the table's middle once it would reach
            // past an edge.)
            let corner = [[0.4, 0.25], [0.4, 0.45], [0.6, 0.25], [0.6, 0.45]][k % 4];
            scatter(
                &mut scene,
                &mut rng,
                "place",
                &c,
                "place_clutter_",
                Some((corner, 0.26 + 0.01 * attempt)),
                cfg.min_gap,
            )?;
            vec![("target".to_string(), Task::Pack)]
        }
        Suite::Inline => {
            // Cups: the cylinders a hand can close around.
            let cups = draw_objects(
                split,
                |o| {
                    let (lo, hi) = o.local_aabb();
                    o.name.contains("cylinder") && o.parts.len() == 1 && (hi.x - lo.x) < 0.08 && hi.z < 0.21
                },
                4,
                &mut rng,
            )?;
            // Far enough apart for the open hand between them.
            scatter(&mut scene, &mut rng, "pick", &cups, "cup_", None, 0.07)?;
            let angle = rng.random_range(-0.4..0.4);
            (0..4).map(|i| (format!("cup_{i}"), Task::Inline { point: [0.5, 0.35], angle })).collect()
        }
        Suite::Stack => {
            let mut blocks = draw_objects(
                split,
                |o| {
                    let (lo, hi) = o.local_aabb();
                    o.name.contains("box") && hi.z < 0.11 && (hi.x - lo.x).min(hi.y - lo.y) < 0.076
                },
                5,
                &mut rng,
            )?;
            // Narrowest first: the easiest to pinch go to the bottom of the stack.
            let narrow = |o: &ObjectSpec| {
                let (lo, hi) = o.local_aabb();
                (hi.x - lo.x).min(hi.y - lo.y)
            };
            blocks.sort_by(|a, b| narrow(a).total_cmp(&narrow(b)));
            // The largest are put on the pick table first, so that all fit.
            for (i, o) in blocks.iter().enumerate().rev() {
                place_random(&mut scene, &mut rng, &cfg, &format!("block_{i}"), "pick", o.clone())?;
            }
            (0..5).map(|i| (format!("block_{i}"), Task::Stack { xy: [0.5, 0.35] })).collect()
        }
    };
    scene.target = steps.first().map(|s| s.0.clone());
    Ok((scene, steps))
}

/// What the likelihood of a placement is measured against.
fn likelihood(cost: &dyn PlaceCost, task: &Task, model: &SceneModel, t: &Isometry3<f64>) -> f64 {
    let pose = t * model.object.frame.pose;
    let pts: Vec<Point3<f64>> = model.object.points.iter().map(|p| t * p).collect();
    let h = cost.eval(&pose, &pts, &mut PoseGradient::default());
    let base = match task {
        Task::Pack => cost.eval(&pose, &[], &mut PoseGradient::default()),
        _ => 0.0,
    };
    likelihood_of(cost.alpha(), h - base)
}

/// `exp(−α · max(cost, 0))`, and 0 for a cost that is not a number (where
/// `max` would make it 0, and the likelihood a perfect 1).
fn likelihood_of(alpha: f64, cost: f64) -> f64 {
    if cost.is_nan() { 0.0 } else { (-alpha * cost.max(0.0)).exp() }
}

/// The likelihood at the executed pose `moved` of `model`'s object, with
/// the task's cost built on the place scene as it is: the place cloud's
/// clutter `seen`, and each object placed before (its points in its own
/// frame) at its pose now.
fn judged_likelihood<'a>(
    task: &Task,
    model: &SceneModel,
    seen: &[Point3<f64>],
    placed: impl Iterator<Item = (Isometry3<f64>, &'a [Point3<f64>])>,
    moved: &Isometry3<f64>,
) -> f64 {
    let band = model.table.z + model.options.plane_band;
    let mut real = model.clone();
    real.clutter = seen.to_vec();
    for (now, local) in placed {
        real.clutter.extend(local.iter().map(|p| now * p).filter(|p| p.z > band));
    }
    likelihood(task.cost(&real).as_ref(), task, model, moved)
}

/// The camera-noise seed with which trial `trial`'s step `step` is
/// observed under the suite seed `seed`: a test that replays a trial
/// observes it with this, to see what the bench saw.
pub fn observe_seed(seed: u64, trial: usize, step: usize) -> u64 {
    seed ^ ((trial * 16 + step) as u64)
}

/// The robot and the judge, built once.
pub struct Bench {
    planner: Planner,
    hand: HandModel,
    arm: ArmModel,
    /// Physics settings of every execution.
    pub params: SimParams,
    /// How every execution is judged.
    pub thresholds: Thresholds,
    /// Options of every plan.
    pub options: PlannerOptions,
    /// Which split the trials' objects come from: the held-out one
    /// (`Split::Test`, the default: the benchmark), or the training one,
    /// for data the grasp networks may learn from ([`trial_scene_in`]).
    pub objects: Split,
    /// Clutter objects added to the place table of every unreachable-target
    /// trial ([`trial_scene_with`]; 0, the default, is the benchmark).
    pub extra_place_clutter: usize,
}

impl Bench {
    /// The bundled robot, networks and jpp-sim's default thresholds.
    pub fn bundled() -> Result<Self> {
        Self::with_planner(Planner::bundled()?)
    }

    /// The bundled hand, arm and judge around `planner`.
    fn with_planner(planner: Planner) -> Result<Self> {
        Ok(Self {
            planner,
            hand: HandModel::bundled()?,
            arm: ArmModel::bundled()?,
            params: SimParams::default(),
            thresholds: Thresholds::default(),
            options: PlannerOptions::default(),
            objects: Split::Test,
            extra_place_clutter: 0,
        })
    }

    /// [`bundled`](Self::bundled), with the grasp networks loaded from
    /// `dir` (`GraspModel::load`) instead of the shipped ones: for
    /// measuring retrained networks before they replace `models/`.
    pub fn with_models(dir: &std::path::Path) -> Result<Self> {
        let model = jpp_core::grasp::GraspModel::load(dir)?;
        let robot = jpp_core::planner::HandArm::bundled(Isometry3::identity())?;
        Self::with_planner(Planner::new(robot, std::sync::Arc::new(model)))
    }

    /// Runs trial `k` of `suite` with planner `who` (a [`PlannerKind`], or
    /// a [`Contender`]).
    pub fn run_trial(&self, suite: Suite, k: usize, seed: u64, who: impl Into<Contender>) -> Result<TrialRecord> {
        Ok(self.trace_trial(suite, k, seed, who)?.0)
    }

    /// [`run_trial`](Self::run_trial), also handing back each step's plan
    /// and execution: what the `trace_trial` example prints, to find out
    /// why one step ended as it did. A step the planner refused with an
    /// error (recorded as `plan_status` `error`) has no plan, and no trace:
    /// it is the last step, and the traces end before it.
    pub fn trace_trial(
        &self,
        suite: Suite,
        k: usize,
        seed: u64,
        who: impl Into<Contender>,
    ) -> Result<(TrialRecord, Vec<StepTrace>)> {
        let who = who.into();
        let (kind, options) = (who.kind(), who.options(&self.options));
        let mut traces = Vec::new();
        let (mut scene, steps) = trial_scene_with(suite, k, seed, self.objects, self.extra_place_clutter)?;
        let place_clutter = scene.objects.iter().filter(|o| o.table == "place").count();
        let mut record = TrialRecord {
            suite: suite.name().into(),
            trial: k,
            seed,
            planner: who.name().into(),
            planner_seed: options.seed,
            place_clutter,
            steps: vec![],
            sequence: steps.len(),
        };
        let mut model: Option<SceneModel> = None;
        // A step's likelihood is judged against the place scene as it is,
        // not as the planner believes it: the place cloud's clutter, and
        // each object placed before where it is now (a stack's top is where
        // the blocks really are). Those objects' points are kept in their
        // own frames, as seen at their picks.
        let mut seen_clutter: Option<Vec<Point3<f64>>> = None;
        let mut placed_before: Vec<(usize, Vec<Point3<f64>>)> = Vec::new();
        for (step, (id, task)) in steps.iter().enumerate() {
            // The cameras are the world's, not the planner's: its time starts
            // with the clouds (the scene's SDFs are built in it).
            let clouds = observe(&scene, id, "place", observe_seed(seed, k, step))?;
            let start = Instant::now();
            let i = scene.object_index(id).ok_or_else(|| Error::Invalid(format!("no object {id}")))?;
            // What the planner refuses (clouds it cannot use: the target
            // hidden behind clutter, too few points of it) fails this step,
            // as a robot's planner would, not the whole benchmark.
            let built = match model.take() {
                None => SceneModel::build(&clouds, &options.scene),
                Some(mut m) => m.replace_pick(&clouds).map(|()| m),
            };
            let planned = built.and_then(|m| {
                let plan = self.planner.plan_in(m.clone(), task, kind, &options, start)?;
                Ok((m, plan))
            });
            let (m, plan) = match planned {
                Ok(mp) => mp,
                Err(e) => {
                    record.steps.push(StepRecord::refused(&scene.objects[i].object.name, &e, start));
                    break;
                }
            };
            let cost = task.cost(&m);
            let seen_clutter = seen_clutter.get_or_insert_with(|| m.clutter.clone());
            let mut rec = StepRecord {
                object: scene.objects[i].object.name.clone(),
                plan_status: plan.status.name().into(),
                grasp_success: false,
                place_success: false,
                likelihood: 0.0,
                planned_likelihood: if plan.succeeded() {
                    likelihood(cost.as_ref(), task, &m, &plan.place_transform)
                } else {
                    0.0
                },
                grasp_probability: plan.grasp_probability,
                failure: String::new(),
                in_hand_shift: None,
                grasp_offset: None,
                release_error: None,
                com_in_palm: None,
                object_clearance: plan.succeeded().then_some(plan.object_clearance),
                descent_allowance: plan.succeeded().then_some(plan.descent_allowance),
                plan_seconds: seconds(&plan),
            };
            if plan.status != PlanStatus::Success {
                rec.failure = format!("no plan ({}): {}", plan.status.name(), short(&plan.reason));
                record.steps.push(rec);
                traces.push(StepTrace { object_id: id.clone(), start: scene.clone(), plan, outcome: None });
                break;
            }
            let before = scene.objects[i].pose.iso();
            let start_scene = scene.clone();
            let out = execute(&scene, &exec_plan(&plan, id)?, &self.hand, &self.arm, &self.params, &self.thresholds)?;
            for (oid, pose) in &out.final_poses {
                if let Some(j) = scene.object_index(oid) {
                    scene.objects[j].pose = *pose;
                }
            }
            rec.grasp_success = out.grasp.success;
            let at = |phase: &str| out.phases.iter().find(|p| p.phase == phase);
            let in_palm = |phase: &str| at(phase).map(|p| p.palm.iso().inverse() * p.object.iso());
            if let (Some(a), Some(b)) = (in_palm("grasp"), in_palm("transfer")) {
                rec.in_hand_shift = Some((a.translation.vector - b.translation.vector).norm());
            }
            // Where the plan has the object in the palm, and at the release.
            let planned_in_palm = plan.grasp_palm.inverse() * before;
            // (A NaN would be written as null, and the file would not read back.)
            let com: [f64; 3] = (planned_in_palm * scene.objects[i].object.centre_of_mass()).coords.into();
            rec.com_in_palm = com.iter().all(|v| v.is_finite()).then_some(com);
            if let Some(a) = in_palm("grasp") {
                rec.grasp_offset = Some((a.translation.vector - planned_in_palm.translation.vector).norm());
            }
            if let Some(p) = at("descend") {
                let planned = plan.place_palm * planned_in_palm;
                rec.release_error = Some((p.object.iso().translation.vector - planned.translation.vector).norm());
            }
            let after = scene.objects[i].pose.iso();
            rec.failure = if !out.grasp.success {
                format!("grasp: {}", out.grasp.reason)
            } else if let Some(p) = out.place.as_ref().filter(|p| !p.success) {
                format!("place: {}", p.reason)
            } else if let Some((link, what)) = out.arm.collisions.first() {
                format!("arm: {link} hit {what}")
            } else if out.arm.unreachable > 0 {
                format!("arm: {} palm poses out of reach ({})", out.arm.unreachable, out.arm.unreachable_in.join(", "))
            } else {
                String::new()
            };
            rec.place_success = out.success;
            if out.success {
                // Which table it rests on now, for the next step's scene.
                scene.objects[i].table = "place".into();
                let moved = after * before.inverse();
                rec.likelihood = if placed_before.is_empty() {
                    likelihood(cost.as_ref(), task, &m, &moved)
                } else {
                    let now = placed_before.iter().map(|(j, local)| (scene.objects[*j].pose.iso(), local.as_slice()));
                    judged_likelihood(task, &m, seen_clutter, now, &moved)
                };
                placed_before.push((i, clouds.object.iter().map(|p| before.inverse() * p).collect()));
            }
            let ok = rec.place_success;
            record.steps.push(rec);
            let placed: Vec<Point3<f64>> = clouds.object.iter().map(|p| plan.place_transform * p).collect();
            traces.push(StepTrace { object_id: id.clone(), start: start_scene, plan, outcome: Some(out) });
            if !ok {
                break;
            }
            // The next pick sees the place scene with this object where the
            // robot believes it put it: the SDF updated, not rebuilt.
            let mut m = m;
            m.add_placed(&placed)?;
            model = Some(m);
        }
        Ok((record, traces))
    }
}

/// One step of [`Bench::trace_trial`].
#[derive(Clone, Debug)]
pub struct StepTrace {
    /// The scene id of the object moved.
    pub object_id: String,
    /// The true scene before the step.
    pub start: Scene,
    /// The plan.
    pub plan: Plan,
    /// Its execution (None without a plan).
    pub outcome: Option<ExecOutcome>,
}

fn seconds(p: &Plan) -> [f64; 5] {
    let t = p.timings;
    [t.sdf, t.priors, t.solve, t.motion, t.total]
}

/// The gist of a reason: up to its first parenthesis or semicolon, with
/// the names of the constraints an infeasible plan missed (not by how much).
fn short(reason: &str) -> String {
    let head = reason.split([';', '(']).next().unwrap_or("").trim().to_string();
    match reason.split_once("the best missed ") {
        Some((_, missed)) => {
            let names: Vec<&str> = missed.split(", ").filter_map(|m| m.split(" by ").next()).take(3).collect();
            format!("{head}; missed {}", names.join(", "))
        }
        None => head,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, Vector3};

    #[test]
    fn the_matched_baseline_is_sequential_with_more_grasp_starts() {
        let base = PlannerOptions::default();
        let m = Contender::SequentialMatched;
        assert_eq!((m.kind(), m.name()), (PlannerKind::Sequential, "sequential-matched"));
        let o = m.options(&base);
        assert_eq!((base.grasp_starts, o.grasp_starts), (3, MATCHED_GRASP_STARTS));
        // About the joint planner's compute: more local solves than the
        // sequential planner's, no more than the joint planner's.
        let matched = o.max_local_solves(PlannerKind::Sequential);
        let sequential = base.max_local_solves(PlannerKind::Sequential);
        let joint = base.max_local_solves(PlannerKind::Joint);
        assert!(matched > sequential, "{matched} local solves, sequential {sequential}");
        assert!(matched <= joint && matched + 1 >= joint, "{matched} local solves, joint {joint}");
        // Nothing else differs.
        let o = PlannerOptions { grasp_starts: base.grasp_starts, ..o };
        assert_eq!(format!("{o:?}"), format!("{base:?}"));
        for k in PlannerKind::ALL {
            let c = Contender::from(k);
            assert_eq!((c.kind(), c.name()), (k, k.name()));
            assert_eq!(format!("{:?}", c.options(&base)), format!("{base:?}"));
            assert_eq!(k.name().parse::<Contender>().unwrap(), c);
        }
        assert_eq!("sequential-matched".parse::<Contender>().unwrap(), m);
        let err = "greedy".parse::<Contender>().unwrap_err().to_string();
        assert!(err.contains("greedy") && err.contains("sequential-matched"), "{err}");
        // Names are unique, and every suite runs joint first (the report
        // pairs the others with it).
        for suite in Suite::ALL {
            let names: Vec<&str> = suite.planners().iter().map(|c| c.name()).collect();
            assert_eq!(names[0], "joint");
            let mut unique = names.clone();
            unique.sort();
            unique.dedup();
            assert_eq!(unique.len(), names.len(), "{names:?}");
        }
    }

    /// A block set on a block is judged against the lower block where it
    /// is. Set centred on that block's top face (the mean of its points
    /// within 5 mm of its top), the placement pays only for its height;
    /// judged against the same block 4 cm off, where a planner may have
    /// believed it was, it also pays the centring term, ½·k·(4 cm)² with
    /// k = 100, α = 10: a likelihood exp(−0.8) times as high.
    #[test]
    fn a_cost_that_is_not_a_number_has_likelihood_zero_not_one() {
        assert_eq!(likelihood_of(2.0, f64::NAN), 0.0);
        assert_eq!(likelihood_of(2.0, -0.3), 1.0);
        assert!((likelihood_of(2.0, 0.5) - (-1.0f64).exp()).abs() < 1e-15);
        assert_eq!(likelihood_of(2.0, f64::INFINITY), 0.0);
    }

    #[test]
    fn a_stacked_block_is_judged_against_where_the_block_below_is() {
        let (scene, steps) = trial_scene(Suite::Stack, 0, 3).unwrap();
        let (id, task) = &steps[0];
        let Task::Stack { xy } = task else { panic!("{task:?}") };
        let clouds = observe(&scene, id, "place", 1).unwrap();
        let m = SceneModel::build(&clouds, &jpp_core::planner::SceneOptions::default()).unwrap();
        let before = scene.objects[scene.object_index(id).unwrap()].pose.iso();
        let local: Vec<Point3<f64>> = clouds.object.iter().map(|p| before.inverse() * p).collect();
        // The block below: this block as picked, moved to stand at the stack's spot (or 4 cm off).
        let at = |dx: f64| {
            let t = Vector3::new(xy[0] + dx - before.translation.x, xy[1] - before.translation.y, 0.0);
            Translation3::from(t + Vector3::z() * (m.table.z - m.object.support_z)) * before
        };
        let below: Vec<Point3<f64>> = local.iter().map(|p| at(0.0) * p).collect();
        let near = |p: &&Point3<f64>| (p.x - xy[0]).hypot(p.y - xy[1]) < 0.06;
        let top = below.iter().filter(near).map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
        let face: Vec<&Point3<f64>> = below.iter().filter(|p| (p.z - top).abs() < 0.005).collect();
        let face_centre = face.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / face.len() as f64;
        // This block's model (its collision points) centred over that face, resting on its top.
        let n = m.object.points.len() as f64;
        let mean = m.object.points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
        let lowest = m.object.points.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        let moved = Isometry3::translation(face_centre.x - mean.x, face_centre.y - mean.y, top - lowest);
        let judge = |dx: f64| judged_likelihood(task, &m, &[], [(at(dx), local.as_slice())].into_iter(), &moved);
        let (real, believed) = (judge(0.0), judge(0.04));
        assert!(real > 0.0 && real <= 1.0, "{real}");
        let ratio = believed / real;
        assert!((ratio - (-0.8f64).exp()).abs() < 0.01, "{believed} / {real} = {ratio}, not exp(-0.8)");
    }
}
