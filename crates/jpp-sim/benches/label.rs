//! Grasp-labelling throughput: grasps labelled per second on this machine,
//! on one thread and on all of them, over a fixed, seeded mix of top and
//! side grasps on training objects. `cargo bench -p jpp-sim --bench label`.
#![allow(clippy::unwrap_used)]

use std::time::Instant;

use jpp_sim::exec::{Grasp, LabelOptions, label_grasp};
use jpp_sim::grasps::{HandReach, side_grasp, top_grasp};
use jpp_sim::hand::HandModel;
use jpp_sim::object::{ObjectSpec, Split, in_split, standard_library};
use jpp_sim::pose::Pose;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;

fn jobs(n: usize, reach: &HandReach) -> Vec<(ObjectSpec, Grasp, u64)> {
    let objects = in_split(&standard_library(), Split::Train);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    (0..n)
        .map(|i| {
            let o = objects[rng.random_range(0..objects.len())].clone();
            let h = o.height();
            let g = if i % 2 == 0 {
                let yaw = rng.random_range(0.0..std::f64::consts::PI);
                top_grasp(reach, [rng.random_range(-0.02..0.02), 0.0], h, yaw, rng.random_range(0.03..0.09), 0.0)
            } else {
                let az = rng.random_range(0.0..std::f64::consts::TAU);
                side_grasp(reach, [0.0, 0.0], rng.random_range(0.3..0.7) * h, az, rng.random_range(0.02..0.08), 0.0)
            };
            (o, g, i as u64)
        })
        .collect()
}

/// Seconds, and every grasp's label in order.
fn run(jobs: &[(ObjectSpec, Grasp, u64)], hand: &HandModel) -> (f64, Vec<bool>) {
    let t = Instant::now();
    let labels = jobs
        .par_iter()
        .map(|(o, g, seed)| {
            let opts = LabelOptions { seed: *seed, ..LabelOptions::default() };
            label_grasp(hand, o, &Pose::default(), g, &opts).unwrap().success
        })
        .collect();
    (t.elapsed().as_secs_f64(), labels)
}

fn main() {
    let hand = HandModel::bundled().unwrap();
    let reach = HandReach::of(&hand);
    let n: usize = std::env::var("JPP_LABEL_N").ok().and_then(|v| v.parse().ok()).unwrap_or(200);
    let jobs = jobs(n, &reach);
    let threads = rayon::current_num_threads();
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    // A warm-up of a few grasps on each pool first (page faults, lazy
    // statics), so that neither timed run pays for them.
    let warm = &jobs[..jobs.len().min(4)];
    one.install(|| run(warm, &hand));
    run(warm, &hand);
    let (t1, labels1) = one.install(|| run(&jobs, &hand));
    let (tn, labelsn) = run(&jobs, &hand);
    assert_eq!(labels1, labelsn, "every grasp's label is the same on one thread and on {threads}");
    let ok1 = labels1.iter().filter(|&&l| l).count();
    println!("grasps: {n}, successes: {ok1} ({:.0} %)", 100.0 * ok1 as f64 / n as f64);
    println!("1 thread:   {:.1} grasps/s ({:.1} ms each)", n as f64 / t1, 1e3 * t1 / n as f64);
    println!("{threads} threads: {:.1} grasps/s, {:.2}x one thread", n as f64 / tn, t1 / tn);
    println!("50 000 grasps at this rate: {:.0} min", 50_000.0 / (n as f64 / tn) / 60.0);
}
