//! The model card's physics evaluation: on every held-out object, from
//! `--views` random cameras, the classifier's top-ranked prior sample
//! against a random prior sample, both simulated.
//! `cargo run --release -p jpp-sim --example eval_grasp_model -- 3 64 2028`
//! (views per object, prior samples, seed).
#![allow(clippy::unwrap_used)]

use jpp_core::grasp::GraspModel;
use jpp_sim::eval::{RankSummary, rank_vs_random};
use jpp_sim::hand::HandModel;
use jpp_sim::object::{Split, in_split, standard_library};

fn main() {
    let args: Vec<u64> = std::env::args().skip(1).map(|a| a.parse().unwrap()).collect();
    let (views, samples, seed) =
        (*args.first().unwrap_or(&3), *args.get(1).unwrap_or(&64), *args.get(2).unwrap_or(&2028));
    let objects = in_split(&standard_library(), Split::Test);
    let t = std::time::Instant::now();
    let trials = rank_vs_random(
        &GraspModel::bundled().unwrap(),
        &HandModel::bundled().unwrap(),
        &objects,
        views as usize,
        samples as usize,
        seed,
    )
    .unwrap();
    let sum = RankSummary::of(&trials);
    let n = sum.trials;
    let mean_p = trials.iter().map(|t| t.top_probability).sum::<f64>() / n as f64;
    println!(
        "{}",
        serde_json::json!({
            "objects": objects.len(), "trials": n, "views_per_object": views, "prior_samples": samples, "seed": seed,
            "top_ranked_successes": sum.top, "random_sample_successes": sum.random,
            "top_ranked_rate": sum.top as f64 / n as f64, "random_sample_rate": sum.random as f64 / n as f64,
            "mean_predicted_probability_of_top": mean_p,
            "sign_test": {"wins": sum.wins, "losses": sum.losses, "p": sum.p},
            "seconds": t.elapsed().as_secs_f64(),
        })
    );
}
