//! The benchmark pipeline end to end, briefly: trials of each suite are
//! generated, planned, executed in physics and recorded, and the report
//! and plots are written. Rates are not asserted here (see docs/results.md).
#![allow(clippy::unwrap_used)]

use jpp_core::planner::PlannerKind;
use jpp_sim::bench::{Bench, Suite, trial_scene};
use jpp_sim::report::{calibration, calibration_markdown, likelihood_png, markdown, paired, summarise};

#[test]
fn a_short_run_records_every_step_and_writes_a_report() {
    let mut bench = Bench::bundled().unwrap();
    let mut records = Vec::new();
    for k in 0..2 {
        records.push(bench.run_trial(Suite::UnreachableTarget, k, 11, PlannerKind::Joint).unwrap());
    }
    records.push(bench.run_trial(Suite::Inline, 0, 11, PlannerKind::Joint).unwrap());
    // The same scene again with another planner seed.
    bench.options.seed = 5;
    records.push(bench.run_trial(Suite::UnreachableTarget, 0, 11, PlannerKind::Joint).unwrap());
    assert_eq!((records[0].planner_seed, records[3].planner_seed), (0, 5));
    for r in &records {
        assert!(!r.steps.is_empty(), "{r:?}");
        for (i, s) in r.steps.iter().enumerate() {
            // Every step has an outcome: a success with a likelihood, or a reason.
            assert_eq!(s.place_success, s.failure.is_empty(), "{s:?}");
            assert!((0.0..=1.0).contains(&s.likelihood));
            assert!(s.place_success || s.likelihood == 0.0);
            assert!(s.plan_seconds[4] > 0.0 && s.plan_seconds[4] >= s.plan_seconds[2]);
            // An executed plan says where it held the object: ahead of the
            // palm frame along the approach (15–28 cm in the benchmark's runs).
            match s.com_in_palm {
                Some(c) => assert!(s.plan_status == "success" && c[0] > 0.0 && c[0] < 0.4, "{s:?}"),
                None => assert_ne!(s.plan_status, "success", "{s:?}"),
            }
            // A sequence goes on only after a success.
            if i + 1 < r.steps.len() {
                assert!(s.place_success);
            }
        }
    }
    // Traced, the first trial ends as it did, with a plan per step and an
    // execution for every plan that succeeded.
    bench.options.seed = 0;
    let (again, traces) = bench.trace_trial(Suite::UnreachableTarget, 0, 11, PlannerKind::Joint).unwrap();
    let gist = |r: &jpp_sim::bench::TrialRecord| -> Vec<_> {
        r.steps.iter().map(|s| (s.plan_status.clone(), s.place_success, s.failure.clone(), s.com_in_palm)).collect()
    };
    assert_eq!(gist(&again), gist(&records[0]));
    assert_eq!(traces.len(), again.steps.len());
    for (t, s) in traces.iter().zip(&again.steps) {
        assert_eq!(t.outcome.is_some(), s.plan_status == "success");
        if let Some(o) = &t.outcome {
            assert_eq!(o.success, s.place_success);
        }
        assert!(t.start.object_index(&t.object_id).is_some());
    }
    let summaries = summarise(&records).unwrap();
    assert_eq!(summaries.len(), 2);
    assert_eq!(summaries[0].trials, 3);
    // The inline trial is rated over its four cups, however far it got.
    assert_eq!((records[2].sequence, summaries[1].steps), (4, 4));
    assert_eq!(summaries[1].attempted, records[2].steps.len());
    // Place successes per planner seed add up to the suite's.
    let by_seed = &summaries[0].places_by_seed;
    assert_eq!(by_seed.keys().copied().collect::<Vec<_>>(), [0, 5]);
    assert_eq!((by_seed[&0].1, by_seed[&5].1), (2, 1));
    assert_eq!(by_seed.values().map(|v| v.0).sum::<usize>(), summaries[0].places);
    assert_eq!(summaries[1].places_by_seed.len(), 1);
    let pairs = paired(&records, PlannerKind::Joint.name()).expect("one record per trial and planner");
    let md = markdown(&summaries, &pairs, "# test\n", &[("inline".into(), "x.png".into())]);
    assert!(md.contains("## unreachable-target") && md.contains("## inline") && md.contains("x.png"));
    // Only the suite run with several planner seeds lists them.
    assert_eq!(md.matches("Place successes per planner seed").count(), 1, "{md}");
    assert!(md.contains(&format!("{}/1 (seed 5)", by_seed[&5].0)), "{md}");
    // Every executed grasp lands in one calibration bin, and every held one is counted.
    let executed: Vec<_> = records.iter().flat_map(|r| &r.steps).filter(|s| s.plan_status == "success").collect();
    let bins = calibration(&records);
    assert_eq!(bins.iter().map(|b| b.grasps).sum::<usize>(), executed.len());
    assert_eq!(bins.iter().map(|b| b.held).sum::<usize>(), executed.iter().filter(|s| s.grasp_success).count());
    assert!(bins.is_empty() || calibration_markdown(&bins).contains("## The grasp term against execution"));
    let png = likelihood_png(&records[..2]).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}

#[test]
fn trial_scenes_repeat_for_a_seed_and_follow_the_suites() {
    for suite in Suite::ALL {
        let (a, steps) = trial_scene(suite, 3, 5).unwrap();
        let (b, _) = trial_scene(suite, 3, 5).unwrap();
        assert_eq!(a.to_json(), b.to_json(), "{}", suite.name());
        let expected = match suite {
            Suite::Inline => 4,
            Suite::Stack => 5,
            _ => 1,
        };
        assert_eq!(steps.len(), expected);
        let place = a.objects.iter().filter(|o| o.table == "place").count();
        match suite {
            Suite::UnreachableTarget => assert!((4..=7).contains(&place)),
            Suite::ClutterPack => assert!((3..=4).contains(&place) && a.objects.len() == place + 4),
            _ => assert_eq!(place, 0),
        }
        // Held-out objects only.
        assert!(a.objects.iter().all(|o| o.object.split() == jpp_sim::object::Split::Test), "{}", suite.name());
    }
}

#[test]
fn denser_scenes_add_the_asked_clutter_on_the_place_table() {
    use jpp_sim::bench::{trial_scene_in, trial_scene_with};
    use jpp_sim::object::Split;
    use jpp_sim::scene::{Scene, SceneConfig};
    let place = |s: &Scene| s.objects.iter().filter(|o| o.table == "place").count();
    let moved = |s: &Scene| {
        let id = s.target.clone().unwrap();
        s.objects.iter().find(|o| o.id == id).unwrap().object.name.clone()
    };
    // Every object's footprint (the circle the scene generator draws) on
    // its table, the generator's edge margin inside the edges: clutter-pack's
    // cluster square, redrawn wider each time a draw does not fit, must
    // not carry it past an edge.
    let margin = SceneConfig::default().edge_margin - 1e-12;
    let on_tables = |s: &Scene, what: &str| {
        for o in &s.objects {
            let c = o.pose.iso().translation.vector;
            let on = s.table(&o.table).unwrap().contains_xy(c.x, c.y, o.object.footprint_radius() + margin);
            assert!(on, "{what}: {} off the {} table or nearer its edge than the margin", o.id, o.table);
        }
    };
    for seed in [1, 2, 3, 7, 11, 2026] {
        for k in 0..Suite::UnreachableTarget.default_trials() {
            let what = format!("unreachable-target trial {k} seed {seed}");
            let (bench, _) = trial_scene_in(Suite::UnreachableTarget, k, seed, Split::Test).unwrap();
            let (dense, _) = trial_scene_with(Suite::UnreachableTarget, k, seed, Split::Test, 3).unwrap();
            assert_eq!(place(&bench), 4 + k % 4, "{what}");
            assert_eq!(place(&dense), 7 + k % 4, "{what}");
            assert_eq!(moved(&bench), moved(&dense), "{what}");
            on_tables(&bench, &what);
            on_tables(&dense, &format!("{what}, 3 more"));
        }
        for k in 0..Suite::ClutterPack.default_trials() {
            let (scene, _) = trial_scene_in(Suite::ClutterPack, k, seed, Split::Test).unwrap();
            assert_eq!(place(&scene), 3 + k % 2, "clutter-pack trial {k} seed {seed}");
            on_tables(&scene, &format!("clutter-pack trial {k} seed {seed}"));
        }
    }
    // The suites without place clutter ignore it; clutter-pack refuses it.
    for suite in [Suite::Inline, Suite::Stack] {
        let (a, _) = trial_scene_with(suite, 1, 5, Split::Test, 3).unwrap();
        assert_eq!(a.to_json(), trial_scene_in(suite, 1, 5, Split::Test).unwrap().0.to_json(), "{}", suite.name());
    }
    let err = trial_scene_with(Suite::ClutterPack, 1, 5, Split::Test, 1).unwrap_err().to_string();
    assert!(err.contains("clutter-pack takes no extra place clutter"), "{err}");
    // A count past any table (a sweep's `extra_place_clutter=1e30` is usize::MAX) is refused, not wrapped.
    for n in [jpp_sim::bench::MAX_EXTRA_PLACE_CLUTTER + 1, usize::MAX] {
        let err = trial_scene_with(Suite::UnreachableTarget, 0, 1, Split::Test, n).unwrap_err().to_string();
        assert!(err.contains("at most"), "{n}: {err}");
    }
}

#[test]
fn training_split_scenes_hold_training_objects_only_and_draw_on_more_of_them() {
    use jpp_sim::bench::trial_scene_in;
    use jpp_sim::object::Split;
    let mut targets = std::collections::BTreeSet::new();
    for k in 0..12 {
        let (scene, steps) = trial_scene_in(Suite::UnreachableTarget, k, 5, Split::Train).unwrap();
        assert!(scene.objects.iter().all(|o| o.object.split() == Split::Train), "trial {k}");
        let target = scene.objects.iter().find(|o| o.id == steps[0].0).unwrap();
        targets.insert(target.object.name.clone());
    }
    // The benchmark cycles through 10 held-out targets; the training split
    // gives every object of the kind, so 12 trials give 12 targets.
    assert_eq!(targets.len(), 12, "{targets:?}");
    // Every suite can be drawn from it (cups and blocks included).
    for suite in Suite::ALL {
        let (scene, _) = trial_scene_in(suite, 0, 5, Split::Train).unwrap();
        assert!(scene.objects.iter().all(|o| o.object.split() == Split::Train), "{}", suite.name());
    }
}

#[test]
fn a_bench_with_networks_from_a_directory_plans_as_the_bundled_ones_do() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
    let loaded = Bench::with_models(&dir).unwrap();
    let bundled = Bench::bundled().unwrap();
    // The same files, so the same trial, step for step.
    let a = loaded.run_trial(Suite::UnreachableTarget, 1, 11, PlannerKind::Joint).unwrap();
    let b = bundled.run_trial(Suite::UnreachableTarget, 1, 11, PlannerKind::Joint).unwrap();
    let view = |r: &jpp_sim::bench::TrialRecord| {
        r.steps.iter().map(|s| (s.plan_status.clone(), s.grasp_probability, s.failure.clone())).collect::<Vec<_>>()
    };
    assert_eq!(view(&a), view(&b));
    // A directory without the networks is an error that names the file.
    let err = Bench::with_models(std::path::Path::new("no/such/models")).err().unwrap().to_string();
    assert!(err.contains("grasp_prior.json"), "{err}");
}

#[test]
fn a_step_the_planner_refuses_with_an_error_fails_alone() {
    // Clouds the planner cannot use (here: a voxel budget no scene fits;
    // in the suites, a target hidden behind clutter) fail that step with
    // the planner's message, instead of ending the whole benchmark.
    let mut bench = Bench::bundled().unwrap();
    bench.options.scene.max_voxels = 10;
    let r = bench.run_trial(Suite::UnreachableTarget, 0, 11, PlannerKind::Joint).unwrap();
    let [s] = &r.steps[..] else { panic!("{:?}", r.steps) };
    assert_eq!((s.plan_status.as_str(), s.place_success, s.grasp_success), ("error", false, false), "{s:?}");
    assert!(s.failure.starts_with("no plan (error): ") && s.failure.contains("max_voxels"), "{}", s.failure);
    let (_, traces) = bench.trace_trial(Suite::UnreachableTarget, 0, 11, PlannerKind::Joint).unwrap();
    assert!(traces.is_empty());
    // The report counts it as a step without a plan.
    let summaries = summarise(&[r]).unwrap();
    assert_eq!((summaries[0].attempted, summaries[0].grasps, summaries[0].places), (1, 0, 0), "{:?}", summaries[0]);
}
