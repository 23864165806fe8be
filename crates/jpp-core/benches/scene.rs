//! The object model's round completion (`planner::RoundFit`): the fit
//! alone, and `SceneModel::build` of a can that clutter partly hid, with
//! the completion and with the box's mirror (the baseline, in the same
//! run). Figures go to docs/benchmarks.md.
//!
//! Run: `cargo bench -p jpp-core --bench scene`
#![allow(clippy::unwrap_used, missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use jpp_core::planner::{RoundFit, Scene, SceneModel, SceneOptions, Table};
use nalgebra::Point3;

/// 120° of a 7.5 cm can's side, 20 cm tall, every 3 mm, with ±1 mm of
/// deterministic radial noise: what a camera sees of it past clutter.
fn partly_hidden_can() -> Vec<Point3<f64>> {
    let (c, r) = ([0.7, 0.05], 0.0375);
    let mut out = Vec::new();
    for a in 0..=40 {
        let t = std::f64::consts::PI + (a as f64 / 40.0 - 0.5) * 120f64.to_radians();
        for k in 0..=66 {
            let noise = 0.001 * ((a * 31 + k * 17) % 21) as f64 / 10.0 - 0.001;
            let rr = r + noise;
            out.push(Point3::new(c[0] + rr * t.cos(), c[1] + rr * t.sin(), 0.003 * k as f64));
        }
    }
    out
}

fn bench(c: &mut Criterion) {
    let cloud = partly_hidden_can();
    assert!(RoundFit::fit(&cloud, 0.01, 0.0015).is_some());
    c.bench_function("scene/round fit, 2 747 points", |b| b.iter(|| RoundFit::fit(black_box(&cloud), 0.01, 0.0015)));
    let table = Table { min: [0.5, -0.2], max: [0.9, 0.2], z: 0.0 };
    let scene = Scene { object_camera: Some(Point3::new(0.1, 0.05, 0.5)), ..Scene::new(cloud, vec![], table) };
    for (name, round_object) in [("box's mirror (baseline)", false), ("round completion", true)] {
        let opts = SceneOptions { round_object, ..SceneOptions::default() };
        assert_eq!(SceneModel::build(&scene, &opts).unwrap().object.round.is_some(), round_object);
        c.bench_function(&format!("scene/model of a partly hidden can, {name}"), |b| {
            b.iter(|| SceneModel::build(black_box(&scene), &opts).unwrap())
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
