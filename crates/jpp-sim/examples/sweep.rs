//! Runs one benchmark suite for one planner with a few settings changed,
//! trials in parallel, and prints the success counts and failure classes:
//! the loop for trying a planner or simulator setting before changing a
//! default (`jpp bench` is the report).
//!
//! ```sh
//! cargo run --release -p jpp-sim --example sweep -- unreachable-target joint 30 2026 \
//!     prior_weight=1.0 transfer_speed=0.2
//! ```
//!
//! `only=K` runs trial K alone. `planner_seeds=0,1,2` runs every trial
//! once per planner seed and prints the place successes per seed: a
//! difference smaller than their spread is noise
//! (docs/results_analysis.md). `out=FILE` also writes every trial's record
//! as JSON (as `jpp bench` writes `trials.json`), to pair two runs trial
//! by trial afterwards (the `compare` example). `models=DIR` plans with the grasp networks in
//! DIR instead of the shipped ones. `extra_place_clutter=N` puts N more
//! clutter objects on every unreachable-target trial's place table
//! (`trial_scene_with`; clutter-pack refuses it).
//!
//! The single-step suites (unreachable-target, clutter-pack) end every
//! run as `jpp bench` does. The sequences (inline, stack) do not: their
//! first steps agree to the bit, later ones differ in some runs, each way
//! deterministic (the trials run here on rayon's workers, there on the
//! main thread; docs/results_analysis.md, "Found, not traced"). Compare a
//! sequence's sweep with another sweep, not with docs/results.md.

use jpp_core::sdf::Gradient;
use jpp_sim::bench::{Bench, Contender, Suite, TrialRecord};
use jpp_sim::report::summarise;
use rayon::prelude::*;

fn set(bench: &mut Bench, key: &str, v: f64) -> anyhow::Result<()> {
    let o = &mut bench.options;
    let t = &mut bench.thresholds;
    match key {
        "grasp_weight" => o.grasp_weight = v,
        "occlusion_thickness" => o.scene.occlusion_thickness = v,
        "carve_tolerance" => o.scene.carve_tolerance = v,
        "fill_shadow" => o.scene.fill_shadow = v > 0.0,
        "round_object" => o.scene.round_object = v > 0.0,
        "round_tolerance" => o.scene.round_tolerance = v,
        "round_max_span" => o.scene.round_max_span = v.to_radians(),
        "sdf_slope" => o.scene.sdf_gradient = if v > 0.0 { Gradient::Slope } else { Gradient::Blended },
        "fill_place_shadow" => o.scene.fill_place_shadow = v > 0.0,
        "place_shadow_max_gap" => o.scene.place_shadow_max_gap = v,
        "prior_weight" => o.prior_weight = v,
        "place_weight" => o.place_weight = v,
        "min_grasp_probability" => o.min_grasp_probability = v,
        "planner_seed" => o.seed = v as u64,
        "prior_mass" => o.prior_mass = v,
        "footprint_margin" => o.footprint_margin = v,
        "object_clearance" => o.object_clearance = v,
        "stack_clearance" => o.stack_clearance = v,
        "fallback_clearance" => o.fallback_clearance = v,
        "hand_object_clearance" => o.hand_object_clearance = v,
        "grasp_starts" => o.grasp_starts = v as usize,
        "places_per_grasp" => o.places_per_grasp = v as usize,
        "joint_grasp_pool" => o.joint_grasp_pool = v as usize,
        "staged_start" => o.staged_start = v > 0.0,
        "grasp_samples" => o.grasp_samples = v as usize,
        "grasp_backoff" => o.grasp_backoff = v,
        "descent_allowance" => o.descent_allowance = v,
        "transfer_clearance" => o.transfer_clearance = v,
        "carry_clearance" => o.carry_clearance = v,
        "carry_tilt" => o.carry_tilt = v.to_radians(),
        "max_outer" => o.solver.max_outer = v as usize,
        "motion_iterations" => o.motion.max_iterations = v as usize,
        "max_inner" => o.solver.max_inner = v as usize,
        "transfer_speed" => t.transfer_speed = v,
        "in_hand_correction" => t.in_hand_correction = v,
        "in_hand_position_noise" => t.in_hand_noise[0] = v,
        "in_hand_rotation_noise" => t.in_hand_noise[1] = v,
        "approach_overshoot" => t.approach_overshoot = v,
        "approach_stop_force" => t.approach_stop_force = v,
        "approach_table_clearance" => t.approach_table_clearance = v,
        "descent_overshoot" => t.descent_overshoot = v,
        "lift_seconds" => t.lift_seconds = v,
        "hold_seconds" => t.hold_seconds = v,
        "dt" => bench.params.dt = v,
        "solver_iterations" => bench.params.solver_iterations = v as usize,
        "finger_extra_iterations" => bench.params.finger_extra_iterations = v as usize,
        "contact_frequency" => bench.params.contact_frequency = v,
        "flex_torque" => bench.params.flex_torque = v,
        "distal_torque" => bench.params.distal_torque = v,
        "link_mass" => bench.params.link_mass = v,
        "fbias" => bench.params.friction_in_bias_pass = v > 0.0,
        "extra_place_clutter" => bench.extra_place_clutter = v as usize,
        _ => anyhow::bail!("unknown setting {key}"),
    }
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [suite, planner, trials, seed, rest @ ..] = args.as_slice() else {
        anyhow::bail!("usage: sweep SUITE PLANNER TRIALS SEED [key=value ...]");
    };
    let suite = Suite::parse(suite)?;
    // A planner's name, or `sequential-matched` (as `jpp bench` runs it).
    let kind: Contender = planner.parse()?;
    let (trials, seed): (usize, u64) = (trials.parse()?, seed.parse()?);
    // `models=DIR` plans with the grasp networks in DIR (retrained ones,
    // before they replace `models/`).
    let models = rest.iter().find_map(|kv| kv.strip_prefix("models="));
    let mut bench = match models {
        Some(dir) => Bench::with_models(std::path::Path::new(dir))?,
        None => Bench::bundled()?,
    };
    // `only=K` runs trial K alone (of the same scenes and seeds).
    let mut only: Option<usize> = None;
    let mut planner_seeds: Option<Vec<u64>> = None;
    let mut out: Option<std::path::PathBuf> = None;
    for kv in rest {
        let (k, v) = kv.split_once('=').ok_or_else(|| anyhow::anyhow!("{kv}: not key=value"))?;
        match k {
            "models" => {}
            "only" => only = Some(v.parse()?),
            "out" => out = Some(v.into()),
            "planner_seeds" => planner_seeds = Some(v.split(',').map(str::parse).collect::<Result<_, _>>()?),
            _ => set(&mut bench, k, v.parse()?)?,
        }
    }
    let planner_seeds = planner_seeds.unwrap_or_else(|| vec![bench.options.seed]);
    if let Some(s) = jpp_sim::report::repeated_seed(&planner_seeds) {
        anyhow::bail!("planner_seeds lists {s} twice: its runs would be counted twice");
    }
    let mut records: Vec<TrialRecord> = Vec::new();
    for &s in &planner_seeds {
        bench.options.seed = s;
        let run: Vec<TrialRecord> = (0..trials)
            .into_par_iter()
            .filter(|k| only.is_none_or(|o| o == *k))
            .map(|k| bench.run_trial(suite, k, seed, kind))
            .collect::<Result<_, _>>()?;
        records.extend(run);
    }
    if let Some(path) = &out {
        std::fs::write(path, serde_json::to_string_pretty(&records)?)?;
    }
    // The report's own summary (the steps the trials ask for, failure
    // kinds), plus the likelihood the plans promised.
    let [sum] = summarise(&records)?.try_into().map_err(|_| anyhow::anyhow!("one suite and planner expected"))?;
    let steps = sum.steps.max(1);
    let planned = records.iter().flat_map(|r| &r.steps).map(|s| s.planned_likelihood).sum::<f64>() / steps as f64;
    // The motion stage's median plan time (the summary has the total's).
    let motion_median =
        jpp_sim::report::median(&records.iter().flat_map(|r| &r.steps).map(|s| s.plan_seconds[3]).collect::<Vec<_>>());
    println!(
        "{} {} {rest:?}: grasp {}/{steps} place {}/{steps} likelihood {:.3} (planned {planned:.3}) shift median {:.3} \
         plan median {:.2} s (motion {:.2} s)",
        sum.suite,
        sum.planner,
        sum.grasps,
        sum.places,
        sum.mean_likelihood,
        sum.median_in_hand_shift,
        sum.plan_seconds[0],
        motion_median
    );
    if sum.places_by_seed.len() > 1 {
        println!("  place per planner seed: {}", sum.places_per_seed());
    }
    println!("  {:3} success", sum.places);
    for (c, k) in &sum.failures {
        println!("  {k:3} {c}");
    }
    for r in &records {
        let s = r.steps.last();
        println!(
            "  trial {:2}{}: {}",
            r.trial,
            if planner_seeds.len() > 1 { format!(" (planner seed {})", r.planner_seed) } else { String::new() },
            s.map(|s| format!(
                "{:>16} F={:.2} clearance {} below {} grasp offset {} release error {} | {}",
                s.object,
                s.grasp_probability,
                s.object_clearance.map_or(" -  ".into(), |c| format!("{c:.2}")),
                s.descent_allowance.map_or("  -  ".into(), |c| format!("{c:.3}")),
                s.grasp_offset.map_or("  -  ".into(), |v| format!("{v:.3}")),
                s.release_error.map_or("  -  ".into(), |v| format!("{v:.3}")),
                if s.failure.is_empty() { "ok" } else { &s.failure }
            ))
            .unwrap_or_default()
        );
    }
    Ok(())
}
