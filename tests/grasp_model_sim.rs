//! The shipped grasp networks, judged in physics: on held-out objects the
//! classifier's top-ranked prior sample succeeds in jpp-sim more often
//! than a random prior sample, by a margin that chance would not give.
#![allow(clippy::unwrap_used)]

use jpp_core::grasp::GraspModel;
use jpp_sim::eval::{RankSummary, rank_vs_random, sign_test_p};
use jpp_sim::hand::HandModel;
use jpp_sim::object::{Split, in_split, standard_library};

#[test]
fn the_classifiers_top_grasp_beats_a_random_prior_sample_on_held_out_objects() {
    let model = GraspModel::bundled().unwrap();
    let hand = HandModel::bundled().unwrap();
    let objects = in_split(&standard_library(), Split::Test);
    assert!(objects.len() >= 20);
    let trials = rank_vs_random(&model, &hand, &objects, 1, 64, 2027).unwrap();
    assert!(trials.len() >= objects.len() - 2, "{} views usable", trials.len());
    let RankSummary { top, random, wins, losses, p, .. } = RankSummary::of(&trials);
    println!("{} trials: top-ranked {top}, random {random}; sign test p = {p:.2e}", trials.len());
    assert!(top > random, "top {top} vs random {random}");
    assert!(p < 0.01, "wins {wins}, losses {losses}: p = {p}");
}

#[test]
fn the_sign_test_matches_the_binomial_tail() {
    // Independent reference: P(X ≥ 8 | n = 10, ½) = (45 + 10 + 1) / 1024.
    assert!((sign_test_p(8, 2) - 56.0 / 1024.0).abs() < 1e-12);
    assert!((sign_test_p(0, 5) - 1.0).abs() < 1e-12);
    assert!((sign_test_p(5, 0) - 1.0 / 32.0).abs() < 1e-12);
}
