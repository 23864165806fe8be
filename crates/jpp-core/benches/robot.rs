//! Kinematics benchmarks (issue 3 targets): FK + tip Jacobian of the
//! iiwa's 7-joint chain, and IK from a random seed, each beside a baseline
//! in the same run. Figures go to docs/benchmarks.md.
//!
//! Run: `cargo bench -p jpp-core --bench robot`
#![allow(clippy::unwrap_used, missing_docs)]

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use jpp_core::robot::{Chain, IkOptions, IkStatus, IkTarget, RobotModel, SphereSet, solve_ik};
use nalgebra::{Isometry3, Point3};

fn model() -> RobotModel {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/iiwa7_reflex/iiwa7_reflex.urdf");
    RobotModel::from_urdf_file(&path, &[]).unwrap()
}

fn chain() -> Chain {
    Chain::new(&model(), "iiwa_link_0", "iiwa_link_ee").unwrap()
}

fn spheres(c: &mut Criterion) {
    let model = model();
    let tips = ["reflex_palm", "reflex_distal_1", "reflex_distal_2", "reflex_distal_3"];
    let set = SphereSet::new(&model, "iiwa_link_0", &tips, &Default::default()).unwrap();
    let n = set.centers.joint_names().len();
    eprintln!("{} spheres over {} variables", set.radii.len(), n);
    let q: Vec<f64> = (0..n).map(|i| 0.5 * (set.centers.lower()[i] + set.centers.upper()[i]) + 0.1).collect();
    let (mut p, mut j) = (vec![Point3::origin(); set.centers.len()], vec![0.0; set.centers.len() * 3 * n]);
    let mut g = c.benchmark_group("spheres_arm_and_hand");
    g.bench_function("jpp_all_centres_with_jacobians", |b| {
        b.iter(|| set.centers.eval(black_box(&q), &mut p, &mut j).unwrap())
    });
    g.finish();
}

fn configs(chain: &Chain, n: usize, mut state: u64) -> Vec<Vec<f64>> {
    (0..n)
        .map(|_| {
            (0..chain.dof())
                .map(|i| {
                    state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    let u = (state >> 11) as f64 / (1u64 << 53) as f64;
                    chain.lower()[i] + (chain.upper()[i] - chain.lower()[i]) * u
                })
                .collect()
        })
        .collect()
}

fn fk(c: &mut Criterion) {
    let chain = chain();
    let qs = configs(&chain, 256, 1);
    let mut frames = vec![Isometry3::identity(); chain.len()];
    let (mut lin, mut ang) = (vec![0.0; 21], vec![0.0; 21]);
    let mut g = c.benchmark_group("fk_7dof");
    let mut i = 0;
    g.bench_function("jpp_fk_plus_tip_jacobian", |b| {
        b.iter(|| {
            i = (i + 1) % qs.len();
            chain.fk(black_box(&qs[i]), &mut frames).unwrap();
            let k = chain.len() - 1;
            let p = Point3::from(frames[k].translation.vector);
            chain.jacobian(&frames, k, &p, &mut lin, &mut ang);
            black_box(&lin);
        })
    });
    // Baseline: the tip Jacobian by central differences of FK (14 FK calls).
    g.bench_function("baseline_fd_jacobian", |b| {
        b.iter(|| {
            i = (i + 1) % qs.len();
            let mut q = qs[i].clone();
            for j in 0..7 {
                q[j] += 1e-6;
                let a = chain.tip_pose(&q).unwrap();
                q[j] -= 2e-6;
                let bb = chain.tip_pose(&q).unwrap();
                q[j] += 1e-6;
                lin[j] = (a.translation.vector - bb.translation.vector).x;
            }
            black_box(&lin);
        })
    });
    g.finish();
}

fn ik(c: &mut Criterion) {
    let chain = chain();
    let targets: Vec<Isometry3<f64>> = configs(&chain, 64, 2).iter().map(|q| chain.tip_pose(q).unwrap()).collect();
    let seeds = configs(&chain, 64, 3);
    let converged = targets
        .iter()
        .zip(&seeds)
        .filter(|(t, s)| {
            solve_ik(&chain, &IkTarget::pose(t), s, &IkOptions::default()).unwrap().status == IkStatus::Converged
        })
        .count();
    eprintln!("IK converged on {converged}/{} targets", targets.len());
    // Per-target wall times (each the best of 5 runs), for a true median.
    let mut per: Vec<f64> = targets
        .iter()
        .zip(&seeds)
        .map(|(t, sd)| {
            (0..5)
                .map(|_| {
                    let start = std::time::Instant::now();
                    black_box(solve_ik(&chain, &IkTarget::pose(t), sd, &IkOptions::default()).unwrap());
                    start.elapsed().as_secs_f64() * 1e6
                })
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    per.sort_by(f64::total_cmp);
    eprintln!(
        "IK per-target median {:.1} µs, p90 {:.1} µs, max {:.1} µs",
        jpp_core::stats::median(&per),
        per[per.len() * 9 / 10],
        per[per.len() - 1]
    );
    let mut g = c.benchmark_group("ik_7dof_full_pose");
    let mut i = 0;
    g.bench_function("jpp_random_seed", |b| {
        b.iter(|| {
            i = (i + 1) % targets.len();
            solve_ik(&chain, &IkTarget::pose(&targets[i]), &seeds[i], &IkOptions::default()).unwrap()
        })
    });
    // Baseline: a seed next to the answer (what warm-started IK costs).
    let near: Vec<Vec<f64>> = configs(&chain, 64, 2).iter().map(|q| q.iter().map(|v| v + 0.05).collect()).collect();
    g.bench_function("baseline_seed_near_answer", |b| {
        b.iter(|| {
            i = (i + 1) % targets.len();
            solve_ik(&chain, &IkTarget::pose(&targets[i]), &near[i], &IkOptions::default()).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, fk, ik, spheres);
criterion_main!(benches);
