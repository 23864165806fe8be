//! Tables and pictures of benchmark trials: success rates per suite and
//! planner, plan times, failure reasons, and per-trial likelihood plots
//! (the paper's Fig. 8 and 12) as PNG.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::bench::TrialRecord;
use crate::eval::sign_test_p;
use crate::{Error, Result};

/// One suite × planner.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Suite name.
    pub suite: String,
    /// Planner name.
    pub planner: String,
    /// Trials run.
    pub trials: usize,
    /// Steps the trials ask for (one per trial, 4 or 5 for the sequences):
    /// the rates' denominator. Those after a failed step of a sequence were
    /// not attempted, and count as failed.
    pub steps: usize,
    /// Steps attempted.
    pub attempted: usize,
    /// Steps whose grasp held.
    pub grasps: usize,
    /// Steps whose placement succeeded.
    pub places: usize,
    /// Mean likelihood at the executed pose over the steps asked for (0 for
    /// failures and steps not attempted).
    pub mean_likelihood: f64,
    /// Median shift of the object in the hand between the lift and the end
    /// of the transfer, over the steps that got that far (metres).
    pub median_in_hand_shift: f64,
    /// End-to-end plan time over the steps attempted: median, mean, sample
    /// standard deviation (seconds).
    pub plan_seconds: [f64; 3],
    /// Failure reasons, counted.
    pub failures: BTreeMap<String, usize>,
    /// (place successes, steps) per planner seed.
    pub places_by_seed: BTreeMap<u64, (usize, usize)>,
}

impl Summary {
    /// Place successes per planner seed: "26/30 (seed 0), 24/30 (seed 1)".
    pub fn places_per_seed(&self) -> String {
        let per: Vec<String> = self.places_by_seed.iter().map(|(s, (p, n))| format!("{p}/{n} (seed {s})")).collect();
        per.join(", ")
    }
}

/// The failure's kind: its text with every number replaced by `x`.
fn kind_of(failure: &str) -> String {
    // Numbers (with a sign or decimals) become `x`, so that like failures count together.
    let mut out = String::new();
    let mut in_number = false;
    let chars: Vec<char> = failure.chars().collect();
    for (i, &c) in chars.iter().enumerate() {
        let starts_number = c.is_ascii_digit() || (c == '-' && chars.get(i + 1).is_some_and(|d| d.is_ascii_digit()));
        if starts_number || (in_number && (c.is_ascii_digit() || c == '.')) {
            if !in_number {
                out.push('x');
            }
            in_number = true;
        } else {
            in_number = false;
            out.push(c);
        }
    }
    out
}

/// The distinct items, each where it first appears (the records are few:
/// a linear search each).
fn in_order_of_appearance<T: PartialEq>(items: impl Iterator<Item = T>) -> Vec<T> {
    let mut out: Vec<T> = Vec::new();
    for x in items {
        if !out.contains(&x) {
            out.push(x);
        }
    }
    out
}

/// The failure counted for each step of a sequence after a failed one.
pub const NOT_ATTEMPTED: &str = "not attempted: an earlier step of the sequence failed";

/// The median (the mean of the middle two of an even count; NaN for none).
pub use jpp_core::stats::median;

/// The mean and the sample standard deviation (n − 1; 0 for one value,
/// NaN for none).
pub fn mean_and_std(values: &[f64]) -> (f64, f64) {
    let n = values.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let ss = values.iter().map(|t| (t - mean).powi(2)).sum::<f64>();
    (mean, if n > 1 { (ss / (n - 1) as f64).sqrt() } else { 0.0 })
}

/// Per suite and planner, in the order they first appear. Errors where
/// two records are of one run (suite, scene seed, trial, planner and
/// planner seed; records of two runs merged by hand): counted twice, they
/// would weigh one run double.
pub fn summarise(records: &[TrialRecord]) -> Result<Vec<Summary>> {
    let mut seen = std::collections::BTreeSet::new();
    for r in records {
        if !seen.insert((r.suite.as_str(), r.seed, r.trial, r.planner.as_str(), r.planner_seed)) {
            return Err(Error::Invalid(format!(
                "two records of {} trial {} (scene seed {}) by {} with planner seed {}: each run is counted once, \
                 so give the records of one run",
                r.suite, r.trial, r.seed, r.planner, r.planner_seed
            )));
        }
    }
    Ok(in_order_of_appearance(records.iter().map(|r| (r.suite.clone(), r.planner.clone())))
        .into_iter()
        .map(|(suite, planner)| {
            let rs: Vec<&TrialRecord> = records.iter().filter(|r| r.suite == suite && r.planner == planner).collect();
            let steps: Vec<_> = rs.iter().flat_map(|r| r.steps.iter()).collect();
            let times: Vec<f64> = steps.iter().map(|s| s.plan_seconds[4]).collect();
            let (mean, std) = mean_and_std(&times);
            let shifts: Vec<f64> = steps.iter().filter_map(|s| s.in_hand_shift).collect();
            let mut places_by_seed: BTreeMap<u64, (usize, usize)> = BTreeMap::new();
            for r in &rs {
                let e = places_by_seed.entry(r.planner_seed).or_default();
                e.0 += r.steps.iter().filter(|s| s.place_success).count();
                e.1 += r.steps_asked();
            }
            let asked: usize = rs.iter().map(|r| r.steps_asked()).sum();
            let mut failures = BTreeMap::new();
            for s in steps.iter().filter(|s| !s.failure.is_empty()) {
                *failures.entry(kind_of(&s.failure)).or_insert(0) += 1;
            }
            if asked > steps.len() {
                failures.insert(NOT_ATTEMPTED.to_string(), asked - steps.len());
            }
            Summary {
                trials: rs.len(),
                steps: asked,
                attempted: steps.len(),
                grasps: steps.iter().filter(|s| s.grasp_success).count(),
                places: steps.iter().filter(|s| s.place_success).count(),
                mean_likelihood: steps.iter().map(|s| s.likelihood).sum::<f64>() / asked.max(1) as f64,
                median_in_hand_shift: median(&shifts),
                plan_seconds: [median(&times), mean, std],
                failures,
                places_by_seed,
                suite,
                planner,
            }
        })
        .collect())
}

/// One planner against a baseline, trial by trial: every scene and
/// planner seed that both planned. A pair is a win where the planner
/// placed more steps than the baseline, a loss where fewer. Rates of a
/// few hundred runs move by several points with the planner's seed alone
/// (docs/results_analysis.md); the pairs say whether a difference is more
/// than that.
#[derive(Clone, Debug, Serialize)]
pub struct Paired {
    /// Suite name.
    pub suite: String,
    /// The planner compared.
    pub planner: String,
    /// The baseline it is compared with.
    pub baseline: String,
    /// Trials planned by both.
    pub pairs: usize,
    /// Trials where the planner placed more steps.
    pub wins: usize,
    /// Trials where the baseline placed more.
    pub losses: usize,
    /// Scenes (suite, scene seed, trial) planned by both, each one's
    /// planner seeds added up: the units that are independent.
    pub scenes: usize,
    /// Scenes where the planner placed more steps over the planner seeds.
    pub scene_wins: usize,
    /// Scenes where the baseline did.
    pub scene_losses: usize,
}

impl Paired {
    /// The exact two-sided sign test on wins against losses (McNemar's
    /// exact test where a trial is one step): the probability of a split
    /// at least this uneven were the two planners equally good. Runs of
    /// one scene under several planner seeds are not independent, so with
    /// more than one planner seed this p is too small: read
    /// [`Paired::scene_p_value`].
    pub fn p_value(&self) -> f64 {
        sign_test(self.wins, self.losses)
    }

    /// The same test over scenes ([`Paired::scene_wins`] against
    /// [`Paired::scene_losses`]).
    pub fn scene_p_value(&self) -> f64 {
        sign_test(self.scene_wins, self.scene_losses)
    }
}

/// `planner` against every other planner of each suite, trial by trial
/// ([`compare`] per suite and baseline, in the order they first appear;
/// a baseline with no trial in common is left out). Errors where a
/// planner holds two records of one trial (records merged from two runs
/// of the same trials): which of them to pair is not defined.
pub fn paired<'a>(records: &'a [TrialRecord], planner: &'a str) -> Result<Vec<Paired>> {
    let others = records.iter().filter(|r| r.planner != planner).map(|r| (r.suite.as_str(), r.planner.as_str()));
    let mut out = Vec::new();
    for (suite, baseline) in in_order_of_appearance(others) {
        let of = |p: &'a str| records.iter().filter(move |r| r.suite == suite && r.planner == p);
        let c = compare(of(planner), of(baseline))
            .map_err(|e| Error::Invalid(format!("{suite}: {planner} against {baseline}: {e}")))?;
        if c.pairs > 0 {
            out.push(Paired {
                suite: suite.to_string(),
                planner: planner.to_string(),
                baseline: baseline.to_string(),
                pairs: c.pairs,
                wins: c.more[0],
                losses: c.more[1],
                scenes: c.scenes,
                scene_wins: c.scene_more[0],
                scene_losses: c.scene_more[1],
            });
        }
    }
    Ok(out)
}

/// Exact two-sided sign test: the probability of a split of `a + b` fair
/// coin tosses at least as uneven as `a` : `b`, twice the one-sided tail
/// of [`sign_test_p`] for the larger side (at most 1).
pub fn sign_test(a: usize, b: usize) -> f64 {
    (2.0 * sign_test_p(a.max(b), a.min(b))).min(1.0)
}

/// Two runs of the same trials compared trial by trial: two settings of
/// one planner (a `sweep … out=` of each), or two planners. Trials are
/// matched by suite, scene seed, trial and planner seed; each side holds
/// at most one record of each.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Comparison {
    /// Trials in both runs.
    pub pairs: usize,
    /// Trials in only one of the runs (first, second): not compared.
    pub unmatched: [usize; 2],
    /// Steps placed over the paired trials (first, second).
    pub placed: [usize; 2],
    /// Steps over the paired trials (first, second).
    pub steps: [usize; 2],
    /// Paired trials where the first placed more steps, and where the second did.
    pub more: [usize; 2],
    /// Scenes (suite, scene seed, trial) with a paired trial: a scene
    /// planned under several planner seeds is one scene.
    pub scenes: usize,
    /// Scenes where the first placed more steps over their paired planner
    /// seeds, and where the second did: the runs of one scene are not
    /// independent, the scenes are.
    pub scene_more: [usize; 2],
    /// Steps placed per scene seed (first, second), over the paired trials.
    pub by_seed: BTreeMap<u64, [usize; 2]>,
    /// Every step of the paired trials by how it ended (first, second):
    /// `placed`, or the failure's class, its text before the first colon
    /// (`no plan (infeasible)`, `grasp`, `place`, `arm`, …), or
    /// [`NOT_ATTEMPTED`] for the steps of a sequence after a failed one.
    pub outcomes: BTreeMap<String, [usize; 2]>,
}

impl Comparison {
    /// The exact two-sided sign test on [`Comparison::more`] (too small a
    /// p where the trials hold several planner seeds of one scene: see
    /// [`Comparison::scene_p_value`]).
    pub fn p_value(&self) -> f64 {
        sign_test(self.more[0], self.more[1])
    }

    /// The exact two-sided sign test on [`Comparison::scene_more`].
    pub fn scene_p_value(&self) -> f64 {
        sign_test(self.scene_more[0], self.scene_more[1])
    }
}

/// The first planner seed that `seeds` lists twice, if any: its runs
/// would be two records of one trial.
pub fn repeated_seed(seeds: &[u64]) -> Option<u64> {
    seeds.iter().enumerate().find_map(|(i, s)| seeds[..i].contains(s).then_some(*s))
}

/// Which side placed more (0 or 1), None for as many.
fn more(placed: [usize; 2]) -> Option<usize> {
    match placed[0].cmp(&placed[1]) {
        std::cmp::Ordering::Greater => Some(0),
        std::cmp::Ordering::Less => Some(1),
        std::cmp::Ordering::Equal => None,
    }
}

/// `first` against `second`, trial by trial. Errors where one side holds
/// two records of one trial (say both planners of a `jpp bench` run: give
/// each side one planner's records).
pub fn compare<'a>(
    first: impl IntoIterator<Item = &'a TrialRecord>,
    second: impl IntoIterator<Item = &'a TrialRecord>,
) -> Result<Comparison> {
    type Key<'a> = (&'a str, u64, usize, u64);
    fn index<'a>(
        records: impl IntoIterator<Item = &'a TrialRecord>,
        side: &str,
    ) -> Result<BTreeMap<Key<'a>, &'a TrialRecord>> {
        let mut by = BTreeMap::new();
        for r in records {
            if by.insert((r.suite.as_str(), r.seed, r.trial, r.planner_seed), r).is_some() {
                return Err(Error::Invalid(format!(
                    "the {side} run holds two records of {} trial {} (scene seed {}, planner seed {}): give each \
                     side the records of one planner from one run",
                    r.suite, r.trial, r.seed, r.planner_seed
                )));
            }
        }
        Ok(by)
    }
    let (a, b) = (index(first, "first")?, index(second, "second")?);
    let only = |x: &BTreeMap<Key, _>, y: &BTreeMap<Key, _>| x.keys().filter(|k| !y.contains_key(*k)).count();
    let mut c = Comparison { unmatched: [only(&a, &b), only(&b, &a)], ..Comparison::default() };
    let mut by_scene: BTreeMap<(&str, u64, usize), [usize; 2]> = BTreeMap::new();
    for (key, ra) in &a {
        let Some(rb) = b.get(key) else { continue };
        c.pairs += 1;
        let mut placed = [0usize; 2];
        for (side, r) in [*ra, *rb].into_iter().enumerate() {
            for step in &r.steps {
                let outcome = if step.place_success {
                    "placed".to_string()
                } else {
                    step.failure.split(':').next().unwrap_or_default().trim().to_string()
                };
                c.outcomes.entry(outcome).or_default()[side] += 1;
                placed[side] += usize::from(step.place_success);
            }
            if r.steps_asked() > r.steps.len() {
                c.outcomes.entry(NOT_ATTEMPTED.to_string()).or_default()[side] += r.steps_asked() - r.steps.len();
            }
            c.steps[side] += r.steps_asked();
            c.placed[side] += placed[side];
            c.by_seed.entry(key.1).or_default()[side] += placed[side];
            by_scene.entry((key.0, key.1, key.2)).or_default()[side] += placed[side];
        }
        if let Some(i) = more(placed) {
            c.more[i] += 1;
        }
    }
    c.scenes = by_scene.len();
    for placed in by_scene.into_values() {
        if let Some(i) = more(placed) {
            c.scene_more[i] += 1;
        }
    }
    Ok(c)
}

/// Edges of the grasp-probability bins of [`calibration`]: the low end is
/// where the planner's trade of grasp against placement lives.
pub const CALIBRATION_EDGES: [f64; 7] = [0.0, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0];

/// The grasp term against execution: a planner's executed grasps whose
/// predicted probability F fell in `range`, and how many held in physics.
/// The planner maximises ln F as the log-probability that the grasp holds;
/// where the observed rate is far from the mean F, the term misleads it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CalibrationBin {
    /// Planner name.
    pub planner: String,
    /// F from `range[0]` (inclusive) to `range[1]` (exclusive; the last
    /// bin includes 1).
    pub range: [f64; 2],
    /// Executed grasps (steps with a plan) in the bin.
    pub grasps: usize,
    /// Those that held.
    pub held: usize,
    /// Their mean F.
    pub mean_predicted: f64,
    /// Those the plan held with the object's centre of mass more than
    /// [`OFF_CENTRE`] from the palm's approach axis (`com_in_palm`).
    pub off_centre: usize,
    /// Those of them that held.
    pub off_centre_held: usize,
}

/// How far (metres) the object's centre of mass may lie from the palm's
/// approach axis before [`calibration`] counts a grasp as off centre: the
/// joint planner's grasps rated low and held farther off centre failed
/// most (docs/results_analysis.md, 2026-12-19).
pub const OFF_CENTRE: f64 = 0.01;

/// Every planner's executed grasps, all suites pooled, binned by F
/// ([`CALIBRATION_EDGES`]); planners in the order they first appear,
/// empty bins left out.
pub fn calibration(records: &[TrialRecord]) -> Vec<CalibrationBin> {
    let planners = in_order_of_appearance(records.iter().map(|r| r.planner.as_str()));
    let last = CALIBRATION_EDGES.len() - 2;
    let mut out = Vec::new();
    for planner in planners {
        // Counts, and the sum of F in `mean_predicted` until the end.
        let mut bins: Vec<CalibrationBin> = (0..=last)
            .map(|k| CalibrationBin {
                planner: planner.to_string(),
                range: [CALIBRATION_EDGES[k], CALIBRATION_EDGES[k + 1]],
                grasps: 0,
                held: 0,
                mean_predicted: 0.0,
                off_centre: 0,
                off_centre_held: 0,
            })
            .collect();
        let executed = records
            .iter()
            .filter(|r| r.planner == planner)
            .flat_map(|r| r.steps.iter())
            .filter(|s| s.plan_status == "success" && s.grasp_probability.is_finite());
        for s in executed {
            let f = s.grasp_probability.clamp(0.0, 1.0);
            let b = &mut bins[CALIBRATION_EDGES[1..=last].iter().take_while(|&&e| f >= e).count()];
            b.grasps += 1;
            b.held += s.grasp_success as usize;
            b.mean_predicted += f;
            if s.com_in_palm.is_some_and(|c| c[1].hypot(c[2]) > OFF_CENTRE) {
                b.off_centre += 1;
                b.off_centre_held += s.grasp_success as usize;
            }
        }
        out.extend(
            bins.into_iter()
                .filter(|b| b.grasps > 0)
                .map(|b| CalibrationBin { mean_predicted: b.mean_predicted / b.grasps as f64, ..b }),
        );
    }
    out
}

/// The calibration table as a Markdown section (empty without bins).
pub fn calibration_markdown(bins: &[CalibrationBin]) -> String {
    if bins.is_empty() {
        return String::new();
    }
    let mut out = String::from(
        "\n## The grasp term against execution\n\nExecuted grasps, all suites, by the planner's predicted \
         grasp probability F (the classifier's, whose logarithm the planners maximise), and how many held \
         in physics; the last column, those planned with the object's centre of mass more than 1 cm from \
         the palm's approach axis (`com_in_palm`):\n\n| planner | F | grasps | mean F | held | off centre: \
         held |\n|---|---|---|---|---|---|\n",
    );
    for b in bins {
        out += &format!(
            "| {} | {:.2}–{:.2} | {} | {:.3} | {} | {} |\n",
            b.planner,
            b.range[0],
            b.range[1],
            b.grasps,
            b.mean_predicted,
            pct(b.held, b.grasps),
            pct(b.off_centre_held, b.off_centre)
        );
    }
    out
}

/// One suite × object × planner: how the steps that carried that object
/// ended.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ObjectRow {
    /// Suite name.
    pub suite: String,
    /// The object's name (`StepRecord::object`).
    pub object: String,
    /// Planner name.
    pub planner: String,
    /// Steps attempted with the object.
    pub steps: usize,
    /// Those that ended without a plan.
    pub unplanned: usize,
    /// Those whose grasp held.
    pub grasps: usize,
    /// Those whose placement succeeded.
    pub places: usize,
}

/// The row of `rows` that `is` picks, pushed from `new` when there is none
/// yet (rows stay in the order they first appear).
fn row_for<T>(rows: &mut Vec<T>, is: impl Fn(&T) -> bool, new: impl FnOnce() -> T) -> &mut T {
    let i = match rows.iter().position(is) {
        Some(i) => i,
        None => {
            rows.push(new());
            rows.len() - 1
        }
    };
    &mut rows[i]
}

/// Every step counted by suite, object and planner, each in the order it
/// first appears: which objects the failures of a suite come from.
pub fn by_object(records: &[TrialRecord]) -> Vec<ObjectRow> {
    let mut rows: Vec<ObjectRow> = Vec::new();
    for r in records {
        for s in &r.steps {
            let o = row_for(
                &mut rows,
                |o| o.suite == r.suite && o.object == s.object && o.planner == r.planner,
                || ObjectRow {
                    suite: r.suite.clone(),
                    object: s.object.clone(),
                    planner: r.planner.clone(),
                    steps: 0,
                    unplanned: 0,
                    grasps: 0,
                    places: 0,
                },
            );
            o.steps += 1;
            o.unplanned += (s.plan_status != "success") as usize;
            o.grasps += s.grasp_success as usize;
            o.places += s.place_success as usize;
        }
    }
    rows
}

/// The rows of [`by_object`] as a Markdown section: a table per suite, an
/// object per line and a column per planner (empty without rows).
pub fn by_object_markdown(rows: &[ObjectRow]) -> String {
    if rows.is_empty() {
        return String::new();
    }
    let mut out = String::from(
        "\n## Object by object\n\nPlaced of the steps that carried each object, and of those that did not \
         place, how many had no plan and how many grasps did not hold (the rest failed on the transfer, \
         the release or the arm's check: a collision or a pose out of reach):\n",
    );
    for suite in in_order_of_appearance(rows.iter().map(|r| r.suite.as_str())) {
        let planners = in_order_of_appearance(rows.iter().filter(|r| r.suite == suite).map(|r| r.planner.as_str()));
        out += &format!("\n{suite}:\n\n| object | {} |\n|---|", planners.join(" | "));
        out += &"---|".repeat(planners.len());
        out += "\n";
        for object in in_order_of_appearance(rows.iter().filter(|r| r.suite == suite).map(|r| r.object.as_str())) {
            out += &format!("| {object} |");
            for planner in &planners {
                match rows.iter().find(|r| r.suite == suite && r.object == object && r.planner == *planner) {
                    Some(r) => {
                        let not_held = r.steps.saturating_sub(r.unplanned + r.grasps);
                        out += &format!(" {}/{} · {} no plan · {} not held |", r.places, r.steps, r.unplanned, not_held)
                    }
                    None => out += " – |",
                }
            }
            out += "\n";
        }
    }
    out
}

fn pct(a: usize, b: usize) -> String {
    if b == 0 { "–".into() } else { format!("{:.0} % ({a}/{b})", 100.0 * a as f64 / b as f64) }
}

/// What the paper reports for a suite and planner (Sec. V, real robot).
fn paper(suite: &str, planner: &str) -> &'static str {
    match (suite, planner) {
        ("unreachable-target", "joint") => "80 % place; 58 ± 27 s",
        ("unreachable-target", "sequential") => "lower; 71 ± 37 s",
        ("unreachable-target", "sampling") => "lower; 40 ± 6 s",
        ("clutter-pack", "joint") => "69 % place",
        ("clutter-pack", "sequential") => "lower",
        (_, "sequential-matched") => "not run",
        _ => "qualitative",
    }
}

/// The Markdown report: a table per suite, the planners compared trial by
/// trial (`pairs`, from [`paired`]), then the failure reasons.
pub fn markdown(summaries: &[Summary], pairs: &[Paired], header: &str, plots: &[(String, String)]) -> String {
    let mut out = String::from(header);
    let suites = in_order_of_appearance(summaries.iter().map(|s| s.suite.as_str()));
    for suite in suites {
        out += &format!("\n## {suite}\n\n");
        out += "| planner | runs | steps | grasp success | place success | mean likelihood | in-hand shift (median) | plan time median | mean ± std | paper (Fig. 7 / 11) |\n";
        out += "|---|---|---|---|---|---|---|---|---|---|\n";
        for s in summaries.iter().filter(|s| s.suite == suite) {
            // No step got as far as the transfer: no shift to give.
            let shift = if s.median_in_hand_shift.is_finite() {
                format!("{:.3} m", s.median_in_hand_shift)
            } else {
                "–".to_string()
            };
            out += &format!(
                "| {} | {} | {} | {} | {} | {:.2} | {shift} | {:.2} s | {:.2} ± {:.2} s | {} |\n",
                s.planner,
                s.trials,
                s.steps,
                pct(s.grasps, s.steps),
                pct(s.places, s.steps),
                s.mean_likelihood,
                s.plan_seconds[0],
                s.plan_seconds[1],
                s.plan_seconds[2],
                paper(suite, &s.planner)
            );
        }
        if summaries.iter().any(|s| s.suite == suite && s.places_by_seed.len() > 1) {
            out += "\nPlace successes per planner seed (the same scenes; the planner's own random choices differ):\n\n";
            for s in summaries.iter().filter(|s| s.suite == suite) {
                let rates: Vec<f64> = s.places_by_seed.values().map(|(p, n)| *p as f64 / (*n).max(1) as f64).collect();
                let (lo, hi) =
                    rates.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| (a.min(*r), b.max(*r)));
                let range = if (hi - lo) * 100.0 < 0.5 {
                    format!("{:.0} %", 100.0 * lo)
                } else {
                    format!("{:.0}–{:.0} %", 100.0 * lo, 100.0 * hi)
                };
                out += &format!("- {}: {}; {range}\n", s.planner, s.places_per_seed());
            }
        }
        let compared: Vec<&Paired> = pairs.iter().filter(|p| p.suite == suite).collect();
        if !compared.is_empty() {
            out += "\nRun by run (the same scene and planner seed planned by both; a win places more steps), and \
                    scene by scene (each scene's planner seeds added up: a scene's runs are not independent, \
                    so its p is the one to read); exact sign tests, two-sided:\n\n";
            for p in compared {
                out += &format!(
                    "- {} against {}: more in {}, fewer in {}, as many in {} of {} runs, p = {:.2e}; \
                     more in {}, fewer in {}, as many in {} of {} scenes, p = {:.2e}\n",
                    p.planner,
                    p.baseline,
                    p.wins,
                    p.losses,
                    p.pairs - p.wins - p.losses,
                    p.pairs,
                    p.p_value(),
                    p.scene_wins,
                    p.scene_losses,
                    p.scenes - p.scene_wins - p.scene_losses,
                    p.scenes,
                    p.scene_p_value()
                );
            }
        }
        for s in summaries.iter().filter(|s| s.suite == suite) {
            // Of the steps attempted: a step not attempted failed before it.
            // Every kind tied for the most, in the failures' order.
            let kinds = s.failures.iter().filter(|(w, _)| *w != NOT_ATTEMPTED);
            if let Some(n) = kinds.clone().map(|(_, n)| *n).max() {
                let top: Vec<&str> = kinds.filter(|(_, m)| **m == n).map(|(w, _)| w.as_str()).collect();
                let (label, list) =
                    if top.len() == 1 { ("failure", top[0].to_string()) } else { ("failures, tied", top.join("; ")) };
                out += &format!(
                    "\nMost common {label}, {}: {list} ({n} of {} steps attempted{}).",
                    s.planner,
                    s.attempted,
                    if top.len() == 1 { "" } else { " each" }
                );
            }
        }
        out += "\n\nFailures:\n\n";
        for s in summaries.iter().filter(|s| s.suite == suite) {
            if s.failures.is_empty() {
                out += &format!("- {}: none\n", s.planner);
            }
            for (what, n) in &s.failures {
                out += &format!("- {}: {what} ×{n}\n", s.planner);
            }
        }
        if let Some((_, file)) = plots.iter().find(|(s, _)| s == suite) {
            out += &format!(
                "\n![{suite}: likelihood per step]({file})\n\nLikelihood at the executed pose per step \
                 (0 = failed), trials left to right, within a trial its steps, within a step a dot per planner and \
                 planner seed (each planner's seeds side by side in its colour, lowest seed left); joint blue, \
                 sequential orange, sequential-matched purple, sampling green.\n"
            );
        }
    }
    out
}

/// 3 × 5 bitmaps of the digits and the point, row by row (bit 2 = left).
const GLYPHS: [(char, [u8; 5]); 11] = [
    ('0', [7, 5, 5, 5, 7]),
    ('1', [2, 6, 2, 2, 7]),
    ('2', [7, 1, 7, 4, 7]),
    ('3', [7, 1, 7, 1, 7]),
    ('4', [5, 5, 7, 1, 1]),
    ('5', [7, 4, 7, 1, 7]),
    ('6', [7, 4, 7, 5, 7]),
    ('7', [7, 1, 1, 1, 1]),
    ('8', [7, 5, 7, 5, 7]),
    ('9', [7, 5, 7, 1, 7]),
    ('.', [0, 0, 0, 0, 2]),
];

struct Image {
    w: usize,
    h: usize,
    rgb: Vec<u8>,
}

impl Image {
    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            let i = (y as usize * self.w + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }
    fn rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: [u8; 3]) {
        for y in y0..=y1 {
            for x in x0..=x1 {
                self.put(x, y, c);
            }
        }
    }
    /// Text of digits and points, 2 px per font pixel, top-left at (x, y).
    fn text(&mut self, x: i64, y: i64, s: &str) {
        for (k, ch) in s.chars().enumerate() {
            let Some((_, rows)) = GLYPHS.iter().find(|g| g.0 == ch) else { continue };
            for (r, bits) in rows.iter().enumerate() {
                for b in 0..3 {
                    if bits & (4 >> b) != 0 {
                        let (px, py) = (x + (k as i64) * 8 + 2 * b as i64, y + 2 * r as i64);
                        self.rect(px, py, px + 1, py + 1, [40, 40, 40]);
                    }
                }
            }
        }
    }
}

/// Colour of a planner in the plots.
fn colour(planner: &str) -> [u8; 3] {
    match planner {
        "joint" => [40, 90, 220],
        "sequential" => [240, 140, 20],
        "sequential-matched" => [150, 60, 170],
        _ => [30, 160, 60],
    }
}

/// The per-step likelihood plot of one suite's records, as PNG bytes.
pub fn likelihood_png(records: &[TrialRecord]) -> Result<Vec<u8>> {
    let planners: Vec<&str> = {
        let mut v: Vec<&str> = records.iter().map(|r| r.planner.as_str()).collect();
        v.sort();
        v.dedup();
        v
    };
    let columns = records.iter().map(|r| (r.trial, r.steps_asked())).fold(BTreeMap::new(), |mut m, (t, n)| {
        let e = m.entry(t).or_insert(0usize);
        *e = (*e).max(n.max(1));
        m
    });
    let seeds: Vec<u64> = {
        let mut v: Vec<u64> = records.iter().map(|r| r.planner_seed).collect();
        v.sort();
        v.dedup();
        v
    };
    let slots: usize = columns.values().sum::<usize>().max(1);
    // A step's slot holds a dot column 3 px wide for every planner and
    // planner seed, planner by planner.
    let dots = (planners.len() * seeds.len()).max(1) as i64;
    let (left, top, plot_h, slot_w) = (40i64, 16i64, 200i64, (3 * dots + 5).max(14));
    let w = (left + slots as i64 * slot_w + 20) as usize;
    let h = (top + plot_h + 40) as usize;
    let mut img = Image { w, h, rgb: vec![255; w * h * 3] };
    let y_of = |v: f64| top + plot_h - (v.clamp(0.0, 1.0) * plot_h as f64).round() as i64;
    for (v, label) in [(0.0, "0"), (0.5, "0.5"), (1.0, "1")] {
        let y = y_of(v);
        img.rect(left, y, w as i64 - 10, y, [220, 220, 220]);
        img.text(4, y - 4, label);
    }
    img.rect(left, top, left, top + plot_h, [120, 120, 120]);
    let mut x0 = left;
    for (&trial, &n) in &columns {
        if trial % 5 == 0 {
            img.text(x0, top + plot_h + 8, &trial.to_string());
        }
        for r in records.iter().filter(|r| r.trial == trial) {
            let k = planners.iter().position(|p| *p == r.planner).unwrap_or(0) * seeds.len()
                + seeds.iter().position(|&p| p == r.planner_seed).unwrap_or(0);
            let k = k as i64;
            // A step not attempted (after a failed one) is a failure: 0.
            let values = r.steps.iter().map(|s| s.likelihood).chain(std::iter::repeat(0.0));
            for (s, likelihood) in values.take(r.steps_asked()).enumerate() {
                let x = x0 + s as i64 * slot_w + 3 + 3 * k;
                let y = y_of(likelihood);
                img.rect(x - 1, y - 1, x + 1, y + 1, colour(&r.planner));
            }
        }
        x0 += n as i64 * slot_w;
    }
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w as u32, h as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().map_err(|e| Error::Io(e.to_string()))?;
        wr.write_image_data(&img.rgb).map_err(|e| Error::Io(e.to_string()))?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference: the same tail in exact integers (C(n, i) and 2ⁿ fit
    /// in u128 up to n = 100).
    fn exact(a: usize, b: usize) -> f64 {
        let (n, k) = (a + b, a.min(b));
        let mut c: u128 = 1;
        let mut tail: u128 = 0;
        for i in 0..=k {
            if i > 0 {
                c = c * (n - i + 1) as u128 / i as u128;
            }
            tail += c;
        }
        (2.0 * tail as f64 / (1u128 << n) as f64).min(1.0)
    }

    #[test]
    fn the_sign_test_matches_exact_integer_arithmetic() {
        // By hand: 1 of 10 is 2 (1 + 10) / 1024.
        assert!((sign_test(1, 9) - 22.0 / 1024.0).abs() < 1e-15);
        assert_eq!(sign_test(0, 0), 1.0);
        assert_eq!(sign_test(5, 5), 1.0);
        for n in 1..=100 {
            for a in 0..=n {
                let (got, want) = (sign_test(a, n - a), exact(a, n - a));
                assert!((got - want).abs() <= 1e-10 * want, "{a} of {n}: {got} vs {want}");
                assert_eq!(got, sign_test(n - a, a));
            }
        }
        // Far past where 2⁻ⁿ underflows, the tail is still a number.
        let p = sign_test(600, 1400);
        assert!(p > 0.0 && p < 1e-60, "{p}");
    }

    fn record(suite: &str, planner: &str, trial: usize, planner_seed: u64, placed: &[bool]) -> TrialRecord {
        let step = |ok: &bool| crate::bench::StepRecord {
            object: "box".into(),
            plan_status: "success".into(),
            grasp_success: true,
            place_success: *ok,
            likelihood: 0.0,
            planned_likelihood: 0.0,
            grasp_probability: 0.5,
            failure: if *ok { String::new() } else { "place: x".into() },
            in_hand_shift: None,
            grasp_offset: None,
            release_error: None,
            com_in_palm: None,
            object_clearance: None,
            descent_allowance: None,
            plan_seconds: [0.0; 5],
        };
        TrialRecord {
            suite: suite.into(),
            trial,
            seed: 7,
            planner: planner.into(),
            planner_seed,
            place_clutter: 4,
            steps: placed.iter().map(step).collect(),
            sequence: placed.len(),
        }
    }

    #[test]
    fn a_planner_seed_listed_twice_is_found() {
        assert_eq!(repeated_seed(&[0, 1, 0]), Some(0));
        assert_eq!(repeated_seed(&[2, 3, 3, 2]), Some(3), "the first repeat in list order");
        assert_eq!((repeated_seed(&[0, 1, 2]), repeated_seed(&[])), (None, None));
    }

    #[test]
    fn a_run_recorded_twice_is_refused_not_counted_twice() {
        let mut records = vec![
            record("u", "joint", 0, 0, &[true]),
            record("u", "joint", 0, 1, &[true]),
            record("u", "sequential", 0, 0, &[false]),
            record("s", "joint", 0, 0, &[true]),
        ];
        let mut other_scene = record("u", "joint", 0, 0, &[false]);
        other_scene.seed += 1;
        records.push(other_scene);
        assert_eq!(summarise(&records).unwrap()[0].trials, 3, "runs that differ in any one key are all counted");
        records.push(record("u", "joint", 0, 1, &[false]));
        let err = summarise(&records).unwrap_err().to_string();
        assert!(err.contains("two records of u trial 0") && err.contains("joint with planner seed 1"), "{err}");
    }

    #[test]
    fn failures_count_together_whatever_their_numbers() {
        for (text, kind) in [
            ("grasp: object rose -0.013 m of the 0.100 m lift", "grasp: object rose x m of the x m lift"),
            ("arm: iiwa_link_4 hit place_clutter_3", "arm: iiwa_link_x hit place_clutter_x"),
            (
                "place: clutter object \"place_clutter_1\" tipped 91.6°",
                "place: clutter object \"place_clutter_x\" tipped x°",
            ),
            (
                "no plan (infeasible): missed rest_height, footprint",
                "no plan (infeasible): missed rest_height, footprint",
            ),
            // A hyphen is a sign only before a digit.
            ("no-path at -5", "no-path at x"),
        ] {
            assert_eq!(kind_of(text), kind, "{text}");
        }
    }

    /// A likelihood plot, decoded.
    struct Plot {
        width: usize,
        height: usize,
        rgb: Vec<u8>,
    }

    impl Plot {
        fn of(records: &[TrialRecord]) -> Self {
            let bytes = likelihood_png(records).unwrap();
            let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
            let mut rgb = vec![0; reader.output_buffer_size().unwrap()];
            let info = reader.next_frame(&mut rgb).unwrap();
            Self { width: info.width as usize, height: info.height as usize, rgb }
        }

        /// The colour at pixel (x, y).
        fn at(&self, x: usize, y: usize) -> [u8; 3] {
            let k = 3 * (y * self.width + x);
            [self.rgb[k], self.rgb[k + 1], self.rgb[k + 2]]
        }
    }

    #[test]
    fn the_likelihood_plot_puts_each_step_where_its_likelihood_is() {
        // Two trials of one step: joint 1.0 and sequential 0.0 in trial 0,
        // joint 0.5 in trial 1. The layout (40 px left, 16 px top, 200 px
        // high, 14 px a step, planners 3 px apart in name order) by hand.
        let mut records = vec![
            record("u", "joint", 0, 0, &[true]),
            record("u", "sequential", 0, 0, &[false]),
            record("u", "joint", 1, 0, &[true]),
        ];
        for (r, l) in records.iter_mut().zip([1.0, 0.0, 0.5]) {
            r.steps[0].likelihood = l;
        }
        let plot = Plot::of(&records);
        assert_eq!((plot.width, plot.height), (40 + 2 * 14 + 20, 16 + 200 + 40));
        let at = |x, y| plot.at(x, y);
        let (joint, sequential) = (colour("joint"), colour("sequential"));
        assert_eq!(at(43, 16), joint, "trial 0, joint, 1.0 at the top");
        assert_eq!(at(46, 216), sequential, "trial 0, sequential, 0 at the bottom");
        assert_eq!(at(57, 116), joint, "trial 1, joint, 0.5 half way");
        // Nothing where no step is: the 1.0 grid line, and white.
        assert_eq!(at(57, 16), [220, 220, 220]);
        assert_eq!(at(57, 60), [255, 255, 255]);
    }

    #[test]
    fn the_likelihood_plot_puts_each_planner_seed_beside_the_others() {
        // One trial of one step, joint under planner seeds 0 and 1 (0.0
        // and 1.0) and sequential under 0 and 1 (both 1.0): four dot
        // columns 3 px apart, joint's seeds first, lowest seed left. The
        // slot is 3 × 4 + 5 = 17 px.
        let mut records = vec![
            record("u", "joint", 0, 1, &[true]),
            record("u", "joint", 0, 0, &[false]),
            record("u", "sequential", 0, 0, &[true]),
            record("u", "sequential", 0, 1, &[true]),
        ];
        for (r, l) in records.iter_mut().zip([1.0, 0.0, 1.0, 1.0]) {
            r.steps[0].likelihood = l;
        }
        let plot = Plot::of(&records);
        assert_eq!(plot.width, 40 + 17 + 20);
        let at = |x, y| plot.at(x, y);
        let (joint, sequential) = (colour("joint"), colour("sequential"));
        assert_eq!(at(43, 216), joint, "joint, seed 0: failed, at the bottom");
        assert_eq!(at(46, 16), joint, "joint, seed 1: 1.0 at the top");
        assert_ne!(at(46, 216), joint, "seed 1's dot is not at the bottom");
        assert_eq!(at(49, 16), sequential, "sequential, seed 0");
        assert_eq!(at(52, 16), sequential, "sequential, seed 1");
    }

    #[test]
    fn tied_failures_are_all_named_and_a_shift_never_measured_is_a_dash() {
        let mut records = vec![record("t", "joint", 0, 0, &[false]), record("t", "joint", 1, 0, &[false])];
        records[0].steps[0].failure = "grasp: object rose 0.001 m of the 0.100 m lift".into();
        let md = markdown(&summarise(&records).unwrap(), &[], "", &[]);
        assert!(
            md.contains("Most common failures, tied, joint: grasp: object rose x m of the x m lift; place: x (1 of 2 steps attempted each)."),
            "{md}"
        );
        // No step got to the transfer (`in_hand_shift` None): "–", not "NaN m".
        assert!(md.contains("| joint | 2 | 2 | 100 % (2/2) | 0 % (0/2) | 0.00 | – |"), "{md}");
        // One kind ahead: it alone.
        records.push(record("t", "joint", 2, 0, &[false]));
        let md = markdown(&summarise(&records).unwrap(), &[], "", &[]);
        assert!(md.contains("Most common failure, joint: place: x (2 of 3 steps attempted)."), "{md}");
    }

    #[test]
    fn the_median_and_the_sample_std_match_their_definitions() {
        assert_eq!(median(&[3.0, 1.0]), 2.0);
        assert_eq!(median(&[5.0, 1.0, 3.0]), 3.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&[]).is_nan());
        // 2, 4, 4, 4, 5, 5, 7, 9: mean 5, squares summing to 32, so the
        // sample variance is 32 / 7.
        let (m, s) = mean_and_std(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
        assert_eq!(m, 5.0);
        assert!((s - (32.0f64 / 7.0).sqrt()).abs() < 1e-12, "{s}");
        assert_eq!(mean_and_std(&[1.5]), (1.5, 0.0));
    }

    /// A sequence that stopped early counts its steps not attempted as
    /// failed: placing 3 of 4 cups in every trial rates above placing 4,
    /// 4 and then none.
    #[test]
    fn a_sequence_is_rated_over_the_steps_it_asks_for() {
        let mut early = vec![];
        for (trial, placed) in [&[true; 4][..], &[true; 4][..], &[false][..]].into_iter().enumerate() {
            let mut r = record("inline", "early", trial, 0, placed);
            r.sequence = 4;
            early.push(r);
        }
        let late: Vec<TrialRecord> = (0..3)
            .map(|trial| TrialRecord { sequence: 4, ..record("inline", "late", trial, 0, &[true, true, true, false]) })
            .collect();
        let s = summarise(&[early.clone(), late.clone()].concat()).unwrap();
        let (e, l) = (&s[0], &s[1]);
        assert_eq!((e.steps, e.attempted, e.places), (12, 9, 8));
        assert_eq!((l.steps, l.attempted, l.places), (12, 12, 9));
        assert!(l.places * e.steps > e.places * l.steps, "the late failures place more cups");
        assert_eq!(e.failures[NOT_ATTEMPTED], 3);
        assert!(!l.failures.contains_key(NOT_ATTEMPTED));
        assert_eq!(e.places_by_seed[&0], (8, 12));
        // A record written before `sequence` was kept rates over its own steps.
        let old: TrialRecord = serde_json::from_str(
            &serde_json::to_string(&record("u", "joint", 0, 0, &[true])).unwrap().replace(",\"sequence\":1", ""),
        )
        .unwrap();
        assert_eq!((old.sequence, old.steps_asked()), (0, 1));
        // The most common failure is one of the steps attempted.
        let md = markdown(&s, &[], "", &[]);
        assert!(md.contains("Most common failure, early: place: x (1 of 9 steps attempted)"), "{md}");
        // Paired, every step asked for ends one way or another.
        let c = compare(&early, &late).unwrap();
        for side in 0..2 {
            assert_eq!(c.outcomes.values().map(|v| v[side]).sum::<usize>(), c.steps[side], "{c:?}");
        }
        assert_eq!(c.outcomes[NOT_ATTEMPTED], [3, 0]);
        assert!(md.contains(&format!("- early: {NOT_ATTEMPTED} ×3")), "{md}");
    }

    #[test]
    fn a_suite_is_one_section_whatever_the_record_order() {
        let records = [
            record("u", "joint", 0, 0, &[true]),
            record("s", "joint", 0, 0, &[true]),
            record("u", "sequential", 0, 0, &[true]),
        ];
        let md = markdown(&summarise(&records).unwrap(), &[], "", &[]);
        assert_eq!(md.matches("\n## u\n").count(), 1, "{md}");
        assert_eq!(md.matches("\n## s\n").count(), 1, "{md}");
    }

    /// A `trials.json` reads back as written, a step that rated no grasp
    /// (NaN, written as null) included: `compare` and any later report
    /// read these files.
    #[test]
    fn trial_records_read_back_what_they_write() {
        let mut records = vec![record("u", "sequential", 3, 2, &[false, true])];
        records[0].steps[0].grasp_probability = f64::NAN;
        records[0].steps[0].in_hand_shift = Some(0.004);
        let text = serde_json::to_string_pretty(&records).unwrap();
        assert!(text.contains("\"grasp_probability\": null"), "{text}");
        let back: Vec<TrialRecord> = serde_json::from_str(&text).unwrap();
        assert!(back[0].steps[0].grasp_probability.is_nan());
        assert_eq!(back[0].steps[1].grasp_probability, 0.5);
        assert_eq!(serde_json::to_string_pretty(&back).unwrap(), text);
        let e = serde_json::from_str::<Vec<TrialRecord>>(&text.replace("0.5", "\"half\"")).unwrap_err();
        assert!(e.to_string().contains("invalid type"), "{e}");
    }

    /// Two runs of the same trials: matched by suite, scene seed, trial
    /// and planner seed, counted by hand; a side with two records of one
    /// trial is an error.
    #[test]
    fn two_runs_compare_trial_by_trial() {
        let with_seed = |mut r: TrialRecord, seed: u64| {
            r.seed = seed;
            r
        };
        let mut first = vec![
            record("u", "joint", 0, 0, &[true]),
            record("u", "joint", 1, 0, &[false]),
            record("u", "joint", 1, 1, &[true]),
            with_seed(record("u", "joint", 0, 0, &[true]), 8),
            record("u", "joint", 5, 0, &[true]),
        ];
        first[1].steps[0].failure = "grasp: the fingers closed without touching the object".into();
        let mut second = vec![
            record("u", "joint", 0, 0, &[false]),
            record("u", "joint", 1, 0, &[true]),
            record("u", "joint", 1, 1, &[true]),
            with_seed(record("u", "joint", 0, 0, &[false]), 8),
            record("s", "joint", 0, 0, &[true]),
            record("s", "joint", 1, 0, &[true]),
        ];
        second[3].steps[0].failure = "no plan (infeasible): no start met every constraint".into();
        let c = compare(&first, &second).unwrap();
        assert_eq!((c.pairs, c.unmatched, c.placed, c.steps, c.more), (4, [1, 2], [3, 2], [4, 4], [2, 1]));
        assert_eq!(c.by_seed.get(&7), Some(&[2, 2]));
        assert_eq!(c.by_seed.get(&8), Some(&[1, 0]));
        let outcome = |k: &str| c.outcomes.get(k).copied();
        assert_eq!(outcome("placed"), Some([3, 2]));
        assert_eq!(outcome("grasp"), Some([1, 0]));
        assert_eq!(outcome("place"), Some([0, 1]));
        assert_eq!(outcome("no plan (infeasible)"), Some([0, 1]));
        // Scenes: (u, 7, 0) and (u, 8, 0) to the first; (u, 7, 1), its two
        // planner seeds added up, 1 against 2, to the second.
        assert_eq!((c.scenes, c.scene_more), (3, [2, 1]));
        // 2 : 1 of 3 is as even as 3 coin tosses can be uneven: p = 1.
        assert_eq!((c.p_value(), c.scene_p_value()), (1.0, 1.0));
        // Both planners of one run on one side: which joint run is meant is unknown.
        second.push(record("u", "sequential", 0, 0, &[true]));
        let e = compare(&first, &second).unwrap_err().to_string();
        assert!(e.contains("the second run holds two records of u trial 0"), "{e}");
    }

    #[test]
    fn calibration_bins_count_executed_grasps_by_their_predicted_probability() {
        let mut records = vec![record("u", "joint", 0, 0, &[true, true, true, true, true, true])];
        // (F, held, planned): the bins' edges belong to the bin above; F = 1 to the last.
        let steps = [
            (0.01, false, true),
            (0.02, true, true),
            (0.03, false, true),
            (0.6, true, true),
            (1.0, true, true),
            (0.3, false, false),
        ];
        for (s, (f, held, planned)) in records[0].steps.iter_mut().zip(steps) {
            s.grasp_probability = f;
            s.grasp_success = held;
            s.com_in_palm = Some([0.2, 0.0, 0.004]);
            if !planned {
                s.plan_status = "infeasible".into();
            }
        }
        // Off centre: 1.2 cm from the approach axis (held) and 1.01 cm
        // (not held; how far along the axis does not count); one step
        // without a record.
        records[0].steps[1].com_in_palm = Some([0.2, 0.012, 0.0]);
        records[0].steps[2].com_in_palm = Some([0.29, 0.006, -0.0081]);
        records[0].steps[3].com_in_palm = None;
        records.push(record("u", "sequential", 0, 0, &[true]));
        records[1].steps[0].grasp_probability = f64::NAN;
        let bins = calibration(&records);
        let view: Vec<(&str, [f64; 2], usize, usize)> =
            bins.iter().map(|b| (b.planner.as_str(), b.range, b.grasps, b.held)).collect();
        assert_eq!(view, [("joint", [0.0, 0.02], 1, 0), ("joint", [0.02, 0.05], 2, 1), ("joint", [0.5, 1.0], 2, 2)]);
        assert!((bins[1].mean_predicted - 0.025).abs() < 1e-12 && (bins[2].mean_predicted - 0.8).abs() < 1e-12);
        let md = calibration_markdown(&bins);
        let off: Vec<(usize, usize)> = bins.iter().map(|b| (b.off_centre, b.off_centre_held)).collect();
        assert_eq!(off, [(0, 0), (2, 1), (0, 0)]);
        assert!(md.contains("| joint | 0.02–0.05 | 2 | 0.025 | 50 % (1/2) | 50 % (1/2) |"), "{md}");
        assert!(md.contains("| joint | 0.50–1.00 | 2 | 0.800 | 100 % (2/2) | – |"), "{md}");
        assert_eq!(calibration_markdown(&[]), "");
    }

    #[test]
    fn objects_are_counted_per_suite_and_planner_with_how_their_steps_failed() {
        let mut records = vec![
            record("u", "joint", 0, 0, &[true]),
            record("u", "joint", 1, 0, &[false]),
            record("u", "joint", 2, 0, &[false]),
            record("u", "sequential", 0, 0, &[false]),
            record("s", "joint", 0, 0, &[true, true, false]),
        ];
        records[1].steps[0].object = "l_block".into();
        records[1].steps[0].grasp_success = false;
        records[3].steps[0].plan_status = "infeasible".into();
        records[3].steps[0].grasp_success = false;
        records[4].steps[1].object = "cup".into();
        let rows = by_object(&records);
        let view: Vec<(&str, &str, &str, usize, usize, usize, usize)> = rows
            .iter()
            .map(|r| {
                (r.suite.as_str(), r.object.as_str(), r.planner.as_str(), r.steps, r.unplanned, r.grasps, r.places)
            })
            .collect();
        assert_eq!(
            view,
            [
                ("u", "box", "joint", 2, 0, 2, 1),
                ("u", "l_block", "joint", 1, 0, 0, 0),
                ("u", "box", "sequential", 1, 1, 0, 0),
                ("s", "box", "joint", 2, 0, 2, 1),
                ("s", "cup", "joint", 1, 0, 1, 1),
            ]
        );
        let md = by_object_markdown(&rows);
        assert!(md.contains("u:\n\n| object | joint | sequential |\n|---|---|---|\n"), "{md}");
        assert!(md.contains("| box | 1/2 · 0 no plan · 0 not held | 0/1 · 1 no plan · 0 not held |"), "{md}");
        assert!(md.contains("| l_block | 0/1 · 0 no plan · 1 not held | – |"), "{md}");
        assert!(md.contains("s:\n\n| object | joint |\n|---|---|\n| box | 1/2"), "{md}");
        assert_eq!(by_object_markdown(&[]), "");
    }

    #[test]
    fn pairs_are_the_same_trial_and_planner_seed_and_count_placed_steps() {
        let (t, f) = (true, false);
        let records = vec![
            record("u", "joint", 0, 0, &[t]),
            record("u", "sequential", 0, 0, &[f]),
            record("u", "joint", 0, 1, &[f]),
            record("u", "sequential", 0, 1, &[t]),
            record("u", "joint", 1, 0, &[t]),
            record("u", "sequential", 1, 0, &[t]),
            record("u", "sampling", 1, 0, &[f]),
            // No joint run of this one: not a pair.
            record("u", "sequential", 2, 0, &[t]),
            // Sequences: two placed against one.
            record("s", "joint", 0, 0, &[t, t, f]),
            record("s", "sequential", 0, 0, &[t, f]),
            // One scene won under each of three planner seeds: three runs,
            // one scene.
            record("w", "joint", 0, 0, &[t]),
            record("w", "sequential", 0, 0, &[f]),
            record("w", "joint", 0, 1, &[t]),
            record("w", "sequential", 0, 1, &[f]),
            record("w", "joint", 0, 2, &[t]),
            record("w", "sequential", 0, 2, &[f]),
        ];
        let p = paired(&records, "joint").expect("one record per trial and planner");
        let view: Vec<(&str, &str, [usize; 6])> = p
            .iter()
            .map(|p| {
                let counts = [p.pairs, p.wins, p.losses, p.scenes, p.scene_wins, p.scene_losses];
                (p.suite.as_str(), p.baseline.as_str(), counts)
            })
            .collect();
        assert_eq!(
            view,
            [
                // Trial 0's two planner seeds cancel: a tie as a scene.
                ("u", "sequential", [3, 1, 1, 2, 0, 0]),
                ("u", "sampling", [1, 1, 0, 1, 1, 0]),
                ("s", "sequential", [1, 1, 0, 1, 1, 0]),
                ("w", "sequential", [3, 3, 0, 1, 1, 0]),
            ]
        );
        // Exact values: 1 : 1 and 1 : 0 are as even as can be (p = 1);
        // 3 : 0 is 2 · (1/2)³ = 0.25, and as one scene 1 : 0 again.
        assert_eq!((p[0].p_value(), p[1].p_value(), p[0].scene_p_value()), (1.0, 1.0, 1.0));
        assert!((p[3].p_value() - 0.25).abs() < 1e-15 && p[3].scene_p_value() == 1.0, "{:?}", p[3]);
        let md = markdown(&summarise(&records).unwrap(), &p, "# t\n", &[]);
        assert!(
            md.contains(
                "joint against sequential: more in 1, fewer in 1, as many in 1 of 3 runs, p = 1.00e0; more in 0, \
                 fewer in 0, as many in 2 of 2 scenes, p = 1.00e0"
            ),
            "{md}"
        );
        assert!(md.contains("more in 3, fewer in 0, as many in 0 of 3 runs, p = 2.50e-1; more in 1"), "{md}");
    }

    #[test]
    fn records_merged_from_two_runs_are_refused_not_paired_by_the_first() {
        let (t, f) = (true, false);
        let mut records = vec![record("u", "joint", 0, 0, &[t]), record("u", "sequential", 0, 0, &[f])];
        assert_eq!(paired(&records, "joint").map(|p| p.len()).ok(), Some(1));
        // The same trial of sequential once more, from another run.
        records.push(record("u", "sequential", 0, 0, &[t]));
        let err = paired(&records, "joint").expect_err("two records of one trial").to_string();
        assert!(err.contains("u: joint against sequential") && err.contains("two records of u trial 0"), "{err}");
    }
}
