//! The grasp data set: deterministic, consistent with the labeller, and
//! written in the layout the training script reads.
#![allow(clippy::unwrap_used)]

use jpp_core::grasp::{GraspConfig, VOXELS};
use jpp_sim::dataset::{DatasetConfig, generate, write};
use jpp_sim::hand::HandModel;
use jpp_sim::object::{Split, in_split, standard_library};

fn small() -> (HandModel, Vec<jpp_sim::object::ObjectSpec>, DatasetConfig) {
    let objects: Vec<_> = in_split(&standard_library(), Split::Train).into_iter().take(2).collect();
    let cfg = DatasetConfig {
        seed: 5,
        views_per_object: 2,
        grasps_per_view: 6,
        image: [120, 90],
        ..DatasetConfig::default()
    };
    (HandModel::bundled().unwrap(), objects, cfg)
}

#[test]
fn views_are_deterministic_and_grasps_sit_near_the_object() {
    let (hand, objects, cfg) = small();
    let a = generate(&hand, &objects, &cfg).unwrap();
    let b = generate(&hand, &objects, &cfg).unwrap();
    assert_eq!(a.len(), 4);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.voxels, y.voxels);
        assert_eq!(x.grasps, y.grasps);
    }
    for v in &a {
        assert_eq!(v.voxels.len(), VOXELS * VOXELS * VOXELS);
        assert!(v.voxels.iter().filter(|&&c| c == 1).count() > 10, "{} sees its object", v.record.object);
        assert!(v.record.points >= 10);
        for (c, _, family) in &v.grasps {
            let g = GraspConfig::from_vector(&c.map(|x| x as f64)).unwrap();
            // Palms within reach of the object frame's origin (the cloud's centroid).
            assert!(g.palm.translation.vector.norm() < 0.5, "{family}: {:?}", g.palm);
            assert!((0.0..=std::f64::consts::FRAC_PI_2).contains(&g.preshape));
        }
    }
    let c = generate(&hand, &objects, &DatasetConfig { seed: 6, ..cfg }).unwrap();
    assert_ne!(a[0].grasps, c[0].grasps);
}

#[test]
fn the_grasps_are_labelled_in_the_configured_physics() {
    // Flexion motors too weak to squeeze (1 mN·m where 0.6 N·m is the
    // default): the same views and grasps, and none of them holds.
    let (hand, objects, cfg) = small();
    let weak =
        DatasetConfig { params: jpp_sim::world::SimParams { flex_torque: 1e-3, ..Default::default() }, ..cfg.clone() };
    let held = |c: &DatasetConfig| {
        let views = generate(&hand, &objects, c).unwrap();
        views.iter().flat_map(|v| &v.grasps).filter(|g| g.1).count()
    };
    let (strong, weak) = (held(&cfg), held(&weak));
    assert!(strong > 0, "some of the default physics' grasps hold");
    assert_eq!(weak, 0, "fingers that cannot squeeze hold nothing ({strong} held with the defaults)");
}

#[test]
fn files_have_the_documented_shapes() {
    let (hand, objects, cfg) = small();
    let views = generate(&hand, &objects, &cfg).unwrap();
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), &views, &serde_json::json!({"test": true})).unwrap();
    let shape = |name: &str| {
        let bytes = std::fs::read(dir.path().join(name)).unwrap();
        npyz::NpyFile::new(&bytes[..]).unwrap().shape().to_vec()
    };
    let n = views.iter().map(|v| v.grasps.len()).sum::<usize>() as u64;
    assert_eq!(shape("voxels.npy"), [4, 32, 32, 32]);
    assert_eq!(shape("extents.npy"), [4, 3]);
    assert_eq!(shape("grasps.npy"), [n, 10]);
    for f in ["labels.npy", "family.npy", "grasp_view.npy"] {
        assert_eq!(shape(f), [n]);
    }
    let records: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("views.json")).unwrap()).unwrap();
    assert_eq!(records.as_array().unwrap().len(), 4);
    assert!(records.as_array().unwrap().iter().all(|r| r["split"] == "train"), "the trainer checks each view's split");
}

#[test]
fn the_summary_counts_the_grasps_and_says_how_they_were_labelled() {
    let (hand, objects, cfg) = small();
    let views = generate(&hand, &objects, &cfg).unwrap();
    let s = jpp_sim::dataset::summary(&cfg, Split::Train, objects.len(), &views, 1.5);
    let grasps: Vec<_> = views.iter().flat_map(|v| &v.grasps).collect();
    assert_eq!(s["grasps"], grasps.len());
    assert_eq!(s["successes"], grasps.iter().filter(|g| g.1).count());
    let families: u64 = ["top", "side", "uniform"].iter().map(|f| s["by_family"][f][0].as_u64().unwrap()).sum();
    assert_eq!(families, grasps.len() as u64);
    assert_eq!(
        (s["split"].as_str(), s["views"].as_u64(), s["config"]["seed"].as_u64()),
        (Some("train"), Some(4), Some(5))
    );
    // What the labels depend on beyond the seed: the physics and the
    // executor's settings, as the labeller used them (their defaults).
    let labelling = &s["labelling"];
    let defaults = serde_json::to_value(jpp_sim::exec::LabelOptions::default()).unwrap();
    assert_eq!(labelling["params"], defaults["params"]);
    assert_eq!(labelling["thresholds"], defaults["thresholds"]);
    assert_eq!(labelling["approach"], serde_json::to_value(cfg.approach).unwrap());
    assert!(labelling.get("seed").is_none(), "each grasp's seed is drawn from the data set's");
    // The grid the trainer copies into grasp_prior.json, which the planner checks.
    assert_eq!(s["grid"], serde_json::json!({"cells": VOXELS, "side_m": jpp_core::grasp::GRID_SIDE}));
}
