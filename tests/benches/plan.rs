//! Plan time per stage and end to end, for the three planners on the same
//! generated scenes (held-out objects, 4–7 clutter objects on the place
//! table, the target at the place table's far corner), measured in one run.
//!
//! `cargo bench -p jpp-e2e --bench plan [-- SCENES]` (default 12 scenes).
//! Prints a Markdown table for docs/benchmarks.md.
#![allow(clippy::unwrap_used)]

use jpp_core::planner::{Planner, PlannerKind, PlannerOptions, Task, Timings};
use jpp_sim::bridge::observe;
use jpp_sim::object::Split;
use jpp_sim::scene::{SceneConfig, generate};
use nalgebra::Point3;

/// Median (of an even count, the mean of the middle two, as
/// `jpp_core::stats::median` and the benchmark report), mean, sample
/// standard deviation (as the report's, `jpp_sim::report::mean_and_std`)
/// and the 95th percentile (nearest rank).
fn stats(mut v: Vec<f64>) -> (f64, f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let (mean, std) = jpp_sim::report::mean_and_std(&v);
    let q = |p: f64| v.get(((p * (v.len() as f64 - 1.0)).round()) as usize).copied().unwrap_or(f64::NAN);
    (jpp_core::stats::median(&v), mean, std, q(0.95))
}

fn main() {
    let scenes: usize = std::env::args().skip(1).find_map(|a| a.parse().ok()).unwrap_or(12);
    let planner = Planner::bundled().unwrap();
    let task = Task::Target { position: Point3::new(0.75, 0.6, 0.1), yaw: 0.0, yaw_weight: 0.01 };
    // The three planners with the defaults, the sequential one given the
    // joint planner's compute (`sequential-matched`), then the joint planner with
    // the carried object kept within 30° of upright, and with the placed
    // object's clearance at the 1 cm it was before change 10, and without
    // change 11's retry at the fallback clearance, and without change 17's
    // staged start (the sequential solution among joint's), and without the
    // place camera (change 18: the place SDF filled only down to the table,
    // not behind what the camera saw), for what those cost.
    let level = PlannerOptions { carry_tilt: 30f64.to_radians(), ..PlannerOptions::default() };
    let close = PlannerOptions { object_clearance: 0.01, ..PlannerOptions::default() };
    let no_retry = PlannerOptions { fallback_clearance: 0.0, ..PlannerOptions::default() };
    let unstaged = PlannerOptions { staged_start: false, ..PlannerOptions::default() };
    // The sequential baseline given the joint planner's compute, as `jpp
    // bench` runs it beside the others.
    let matched = jpp_sim::bench::Contender::SequentialMatched;
    // (label, planner, options, whether the clouds keep the place camera, times, plans found)
    let mut rows: Vec<(String, PlannerKind, PlannerOptions, bool, Vec<Timings>, usize)> = PlannerKind::ALL
        .iter()
        .map(|&k| (k.name().to_string(), k, PlannerOptions::default(), true, vec![], 0))
        .chain([
            (matched.name().to_string(), matched.kind(), matched.options(&PlannerOptions::default()), true, vec![], 0),
            ("joint, carry_tilt 30°".to_string(), PlannerKind::Joint, level, true, vec![], 0),
            ("joint, object_clearance 1 cm".to_string(), PlannerKind::Joint, close, true, vec![], 0),
            ("joint, no fallback".to_string(), PlannerKind::Joint, no_retry, true, vec![], 0),
            ("joint, no staged start".to_string(), PlannerKind::Joint, unstaged, true, vec![], 0),
            ("joint, no place camera".to_string(), PlannerKind::Joint, PlannerOptions::default(), false, vec![], 0),
        ])
        .collect();
    // The median ratios printed at the end (what, numerator, denominator:
    // rows by label, so a row added above cannot shift them), their labels
    // checked before the run rather than after it.
    let ratios = [
        ("joint / sequential", "joint", "sequential"),
        ("joint / sequential-matched", "joint", matched.name()),
        ("joint / sampling", "joint", "sampling"),
        ("joint with carry_tilt 30° / joint", "joint, carry_tilt 30°", "joint"),
        ("joint / joint with object_clearance 1 cm", "joint", "joint, object_clearance 1 cm"),
        ("joint / joint without the fallback", "joint", "joint, no fallback"),
        ("joint / joint without the staged start", "joint", "joint, no staged start"),
        ("joint / joint without the place camera", "joint", "joint, no place camera"),
    ];
    for label in ratios.iter().flat_map(|(_, a, b)| [a, b]) {
        assert!(rows.iter().any(|r| r.0 == *label), "no row labelled {label:?} to take a ratio of");
    }
    let mut failures: std::collections::BTreeMap<String, usize> = Default::default();
    let mut clutter = Vec::new();
    for s in 0..scenes as u64 {
        let cfg = SceneConfig {
            seed: 500 + s,
            place_clutter: 4 + (s % 4) as usize,
            split: Split::Test,
            ..Default::default()
        };
        let scene = generate(&cfg).unwrap();
        let clouds = observe(&scene, "target", "place", s).unwrap();
        let blind = jpp_core::planner::Scene { camera: None, ..clouds.clone() };
        clutter.push(cfg.place_clutter);
        for (label, kind, opts, camera, times, ok) in &mut rows {
            let plan = planner.plan(if *camera { &clouds } else { &blind }, &task, *kind, opts).unwrap();
            times.push(plan.timings);
            *ok += plan.succeeded() as usize;
            if !plan.succeeded() {
                let what = plan.reason.split([';', '(']).next().unwrap_or("").trim().to_string();
                *failures.entry(format!("{label}: {}: {what}", plan.status.name())).or_default() += 1;
            }
        }
    }
    let threads = rayon::current_num_threads();
    println!(
        "{scenes} scenes ({}–{} clutter objects), {threads} threads\n",
        clutter.iter().min().unwrap(),
        clutter.iter().max().unwrap()
    );
    println!("| planner | plans found | total median | mean ± std | p95 | SDF | priors | solve | motion |");
    println!("|---|---|---|---|---|---|---|---|---|");
    let mut medians = std::collections::BTreeMap::new();
    for (label, _, _, _, times, ok) in &rows {
        let total = stats(times.iter().map(|t| t.total).collect());
        let med = |f: fn(&Timings) -> f64| stats(times.iter().map(f).collect()).0;
        medians.insert(label.as_str(), total.0);
        println!(
            "| {label} | {ok}/{scenes} | {:.3} s | {:.3} ± {:.3} s | {:.3} s | {:.3} | {:.3} | {:.3} | {:.3} |",
            total.0,
            total.1,
            total.2,
            total.3,
            med(|t| t.sdf),
            med(|t| t.priors),
            med(|t| t.solve),
            med(|t| t.motion)
        );
    }
    println!();
    for (what, n) in &failures {
        println!("- {what} ×{n}");
    }
    let line: Vec<String> =
        ratios.iter().map(|(what, a, b)| format!("{what} = {:.2}", medians[*a] / medians[*b])).collect();
    println!("\nmedian ratio {}", line.join(", "));
}
