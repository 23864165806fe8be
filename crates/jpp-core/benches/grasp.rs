//! Grasp-network benchmarks (issue 6 targets): the encoder on one object,
//! the head with its gradient on 64 grasps (and by batched central
//! differences, the baseline), and 100 prior samples, in tract. PyTorch on
//! the same inputs: `training/bench_torch.py`. Figures go to
//! docs/benchmarks.md.
//!
//! Run: `cargo bench -p jpp-core --bench grasp`
#![allow(clippy::unwrap_used, missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use jpp_core::grasp::{CONFIG_DIM, GraspModel, ObjectFrame, voxelize_in};
use nalgebra::Point3;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

fn can_cloud() -> Vec<Point3<f64>> {
    (0..600)
        .map(|i| {
            let a = i as f64 * 0.37;
            Point3::new(0.5 + 0.033 * a.cos(), 0.033 * a.sin(), 0.1 * (i as f64 / 600.0))
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let model = GraspModel::bundled().unwrap();
    let cloud = can_cloud();
    let frame = ObjectFrame::from_cloud(&cloud).unwrap();
    let grid = voxelize_in(&cloud, &frame);
    c.bench_function("grasp/encoder, one object (batch 1)", |b| b.iter(|| model.encode(black_box(&grid)).unwrap()));
    let enc = model.encode(&grid).unwrap();
    let prior = model.prior(&enc).unwrap();
    let xs = prior.sample(&mut Xoshiro256PlusPlus::seed_from_u64(0), 64);
    c.bench_function("grasp/head + gradient, 64 grasps", |b| b.iter(|| model.head(&enc, black_box(&xs)).unwrap()));
    // Baseline: the gradient by central differences, all 64 × 20 rows in one call.
    let h = 1e-3;
    let fd: Vec<[f64; CONFIG_DIM]> = xs
        .iter()
        .flat_map(|x| {
            (0..2 * CONFIG_DIM).map(move |j| {
                let mut y = *x;
                y[j / 2] += if j % 2 == 0 { h } else { -h };
                y
            })
        })
        .collect();
    c.bench_function("grasp/head, central differences of 64 grasps (1280 rows)", |b| {
        b.iter(|| model.head(&enc, black_box(&fd)).unwrap())
    });
    c.bench_function("grasp/prior network + 100 samples", |b| {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        b.iter(|| model.prior(&enc).unwrap().sample(&mut rng, 100))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = bench
}
criterion_main!(benches);
