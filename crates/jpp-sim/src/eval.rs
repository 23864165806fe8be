//! Does the grasp classifier pick better grasps than the prior alone?
//! For held-out objects seen from random cameras: sample grasps from the
//! MDN prior, rank them by the classifier, and simulate the top-ranked one
//! and one random prior sample (paper Sec. V, "the classifier's top-ranked
//! grasp against a random MDN sample").

use jpp_core::grasp::{CONFIG_DIM, GraspConfig, GraspModel, voxelize};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::Result;
use crate::camera::render;
use crate::dataset::random_view;
use crate::exec::{Grasp, LabelOptions, grasp_scene, label_grasp};
use crate::hand::HandModel;
use crate::object::ObjectSpec;
use crate::pose::Pose;

/// One object view's pair of trials.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RankTrial {
    /// Library name.
    pub object: String,
    /// The classifier's top-ranked prior sample succeeded in simulation.
    pub top_success: bool,
    /// A random prior sample succeeded.
    pub random_success: bool,
    /// Classifier probability of the top-ranked sample.
    pub top_probability: f64,
    /// Classifier probability of the random sample.
    pub random_probability: f64,
}

/// Runs `views` trials per object (`samples` prior samples each),
/// deterministic for `seed`. Views whose cloud is too small are skipped.
pub fn rank_vs_random(
    model: &GraspModel,
    hand: &HandModel,
    objects: &[ObjectSpec],
    views: usize,
    samples: usize,
    seed: u64,
) -> Result<Vec<RankTrial>> {
    let mut trials = Vec::new();
    for (i, object) in objects.iter().enumerate() {
        for v in 0..views {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ ((i as u64) << 20 | v as u64));
            let (pose, camera) = random_view(object, &mut rng, [200, 150]);
            let cloud = render(&grasp_scene(object, &pose), &camera, rng.random())?.object_cloud(0);
            let Ok(grid) = voxelize(&cloud) else { continue };
            let frame = grid.frame;
            let enc = model.encode(&grid)?;
            let grasps = model.prior(&enc)?.sample_grasps(&mut rng, samples.max(1), hand.preshape_limits);
            if grasps.is_empty() {
                continue;
            }
            let xs: Vec<[f64; CONFIG_DIM]> = grasps.iter().map(GraspConfig::to_vector).collect();
            let scores = model.head(&enc, &xs)?;
            let top = (0..xs.len()).max_by(|&a, &b| scores[a].logit.total_cmp(&scores[b].logit)).unwrap_or(0);
            let random = 0;
            let mut run = |k: usize| -> Result<bool> {
                let g = &grasps[k];
                let grasp = Grasp { palm: Pose::from_iso(&g.palm_world(&frame)), preshape: g.preshape };
                let opts = LabelOptions { seed: rng.random(), ..LabelOptions::default() };
                Ok(label_grasp(hand, object, &pose, &grasp, &opts)?.success)
            };
            let (top_success, random_success) = (run(top)?, run(random)?);
            trials.push(RankTrial {
                object: object.name.clone(),
                top_success,
                random_success,
                top_probability: scores[top].probability(),
                random_probability: scores[random].probability(),
            });
        }
    }
    Ok(trials)
}

/// Tallies of a set of trials.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RankSummary {
    /// Trials.
    pub trials: usize,
    /// Top-ranked samples that succeeded.
    pub top: usize,
    /// Random samples that succeeded.
    pub random: usize,
    /// Pairs where only the top-ranked sample succeeded.
    pub wins: usize,
    /// Pairs where only the random sample succeeded.
    pub losses: usize,
    /// One-sided sign-test p-value of the wins against the losses.
    pub p: f64,
}

impl RankSummary {
    /// Tallies `trials`.
    pub fn of(trials: &[RankTrial]) -> Self {
        let count = |f: &dyn Fn(&RankTrial) -> bool| trials.iter().filter(|t| f(t)).count();
        let wins = count(&|t| t.top_success && !t.random_success);
        let losses = count(&|t| !t.top_success && t.random_success);
        Self {
            trials: trials.len(),
            top: count(&|t| t.top_success),
            random: count(&|t| t.random_success),
            wins,
            losses,
            p: sign_test_p(wins, losses),
        }
    }
}

/// One-sided exact sign test on paired outcomes: the probability of at
/// least `wins` wins among `wins + losses` discordant pairs if either
/// method were as good as the other.
pub fn sign_test_p(wins: usize, losses: usize) -> f64 {
    let n = wins + losses;
    let ln_choose = |n: usize, k: usize| -> f64 { (1..=k).map(|i| ((n - k + i) as f64).ln() - (i as f64).ln()).sum() };
    (wins..=n).map(|k| (ln_choose(n, k) - n as f64 * std::f64::consts::LN_2).exp()).sum::<f64>().min(1.0)
}
