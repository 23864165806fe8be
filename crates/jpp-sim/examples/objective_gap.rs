//! The joint and sequential planners' objectives on the same trials.
//!
//! ```text
//! cargo run --release -p jpp-sim --example objective_gap -- SUITE TRIALS SEED [planner_seed=P] [staged_start=0|1] [place_weight=W]
//! ```
//!
//! Plans the first step of each trial with both planners (no motion) and
//! prints, per trial, each plan's status, object clearance, objective,
//! grasp probability and place likelihood, then how often joint's
//! objective is worse than sequential's where both planned at the same
//! clearance (the two minimise the same function there; see change 17 of
//! docs/results_analysis.md).

use std::time::Instant;

use anyhow::Context;
use jpp_core::planner::{Plan, Planner, PlannerKind, PlannerOptions, SceneModel};
use jpp_sim::bench::{Suite, observe_seed, trial_scene};
use jpp_sim::bridge::observe;
use rayon::prelude::*;

fn plans(planner: &Planner, opts: &PlannerOptions, suite: Suite, k: usize, seed: u64) -> anyhow::Result<[Plan; 2]> {
    let (scene, steps) = trial_scene(suite, k, seed)?;
    let (id, task) = steps.first().context("a trial without steps")?;
    let clouds = observe(&scene, id, "place", observe_seed(seed, k, 0))?;
    let model = SceneModel::build(&clouds, &opts.scene)?;
    let plan = |kind| planner.plan_in(model.clone(), task, kind, opts, Instant::now());
    Ok([plan(PlannerKind::Joint)?, plan(PlannerKind::Sequential)?])
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [suite, trials, seed, rest @ ..] = args.as_slice() else {
        anyhow::bail!("usage: objective_gap SUITE TRIALS SEED [planner_seed=P] [staged_start=0|1] [place_weight=W]");
    };
    let suite = Suite::parse(suite)?;
    let (trials, seed): (usize, u64) = (trials.parse()?, seed.parse()?);
    let mut opts = PlannerOptions { plan_motion: false, ..PlannerOptions::default() };
    for kv in rest {
        let (k, v) = kv.split_once('=').with_context(|| format!("{kv}: not key=value"))?;
        match k {
            "planner_seed" => opts.seed = v.parse()?,
            "staged_start" => opts.staged_start = v.parse::<u8>()? > 0,
            "place_weight" => opts.place_weight = v.parse()?,
            _ => anyhow::bail!("unknown setting {k}"),
        }
    }
    let planner = Planner::bundled()?;
    let rows: Vec<[Plan; 2]> =
        (0..trials).into_par_iter().map(|k| plans(&planner, &opts, suite, k, seed)).collect::<anyhow::Result<_>>()?;
    let (mut pairs, mut worse, mut better, mut gap) = (0, 0, 0, 0.0);
    for (k, [j, s]) in rows.iter().enumerate() {
        let show = |p: &Plan| {
            format!(
                "{:>10} {:11} clearance {:.2} objective {:8.3} F {:.3} L {:.3}",
                p.planner.name(),
                p.status.name(),
                p.object_clearance,
                p.objective,
                p.grasp_probability,
                p.place_likelihood
            )
        };
        println!("{k:3} | {} | {}", show(j), show(s));
        if j.succeeded() && s.succeeded() && j.object_clearance == s.object_clearance {
            pairs += 1;
            worse += (j.objective > s.objective + 1e-6) as usize;
            better += (j.objective < s.objective - 1e-6) as usize;
            gap += j.objective - s.objective;
        }
    }
    println!(
        "{pairs} trials planned by both at the same clearance: joint's objective worse in {worse}, better in {better}, \
         mean joint − sequential {:.3}",
        gap / pairs.max(1) as f64
    );
    Ok(())
}
