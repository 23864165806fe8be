//! Joint-space motion planning for an n-DOF arm, given only a validity
//! checker `valid(q) -> bool` (collision, self-collision, whatever the
//! caller wants): this module knows nothing of robots.
//!
//! - [`rrt_connect`] finds a path with RRT-Connect (Kuffner & LaValle 2000,
//!   "RRT-Connect: An efficient approach to single-query path planning"):
//!   one tree grows from the start and one from the goal. Each iteration
//!   draws a random configuration within the joint limits, *extends* one tree
//!   a step towards it, then greedily *connects* the other tree towards the
//!   new node (repeated steps until it reaches it or is blocked); then the
//!   trees swap roles. A path exists once the trees meet. The direct edge
//!   start → goal is tried first.
//! - [`shortcut`] shortens a path by random shortcutting: two random points
//!   along the path are joined by a straight edge when that edge is valid.
//! - [`plan`] is the two together, with the settings of [`MotionOptions`].
//! - [`time_parametrize`] turns a path into a timed trajectory: one
//!   synchronised trapezoidal (or triangular) velocity profile per straight
//!   segment, starting and stopping at rest, within per-joint velocity and
//!   acceleration limits.
//!
//! Edges are checked by sampling ([`edge_is_valid`]); every point of an edge
//! is within half the resolution (∞-norm) of a checked configuration, so a
//! checker with that much safety margin makes whole edges valid.
//!
//! Misuse (wrong lengths, NaN, bad limits or options) is an [`Error`]; a
//! planning failure is an ordinary outcome, [`MotionFailure`].

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use crate::{Error, Result};

/// Settings of [`rrt_connect`] and [`plan`].
#[derive(Clone, Debug, PartialEq)]
pub struct MotionOptions {
    /// RRT-Connect iterations (one extend of one tree, then a connect of the
    /// other) before giving up. Default 5000.
    pub max_iterations: usize,
    /// Largest joint-space step of one extension, in radians, measured in
    /// the Euclidean (2-) norm. Default 0.2.
    pub step: f64,
    /// Edges are checked at configurations at most this far apart, in
    /// radians, in the ∞-norm (largest joint difference). Default 0.02.
    pub edge_resolution: f64,
    /// Random shortcut attempts made by [`plan`]. Default 200.
    pub shortcut_iterations: usize,
    /// Seed of the random number generator: the same seed and inputs give
    /// the same path.
    pub seed: u64,
}

impl Default for MotionOptions {
    fn default() -> Self {
        MotionOptions { max_iterations: 5000, step: 0.2, edge_resolution: 0.02, shortcut_iterations: 200, seed: 0 }
    }
}

/// Why no path was found. Not an error of the caller: a possible outcome.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum MotionFailure {
    /// The start configuration is not valid.
    #[error("the start configuration is in collision")]
    StartInCollision,
    /// The goal configuration is not valid.
    #[error("the goal configuration is in collision")]
    GoalInCollision,
    /// The trees did not meet within the iteration limit.
    #[error("no path found in {iterations} iterations")]
    NoPath {
        /// Iterations used (the limit).
        iterations: usize,
    },
}

/// A path: waypoints from start to goal, each edge a straight line in joint space.
pub type Waypoints = Vec<Vec<f64>>;

/// Whether the straight edge `a` → `b` is valid: both endpoints and interior
/// configurations at most `resolution` apart (∞-norm) pass `valid`. So every
/// point of the edge is within `resolution / 2` (∞-norm) of a checked one.
/// An edge with a non-finite coordinate is not valid.
///
/// # Panics
/// If `a` and `b` differ in length or `resolution` is not positive.
pub fn edge_is_valid(a: &[f64], b: &[f64], resolution: f64, valid: &dyn Fn(&[f64]) -> bool) -> bool {
    assert_eq!(a.len(), b.len(), "edge endpoints differ in length");
    assert!(resolution > 0.0, "edge resolution must be positive, got {resolution}");
    if !a.iter().chain(b).all(|x| x.is_finite()) || !valid(a) || !valid(b) {
        return false;
    }
    let n = (inf_dist(a, b) / resolution).ceil() as usize;
    let mut q = vec![0.0; a.len()];
    (1..n).all(|k| {
        lerp_into(a, b, k as f64 / n as f64, &mut q);
        valid(&q)
    })
}

/// Plans a path from `start` to `goal` within the joint limits
/// `lower..=upper` with RRT-Connect (see the [module docs](self)).
///
/// On success the path starts exactly at `start`, ends exactly at `goal`,
/// stays within the limits, and every edge passes [`edge_is_valid`] at
/// `opts.edge_resolution`. The path is not smoothed: see [`shortcut`] and [`plan`].
///
/// # Errors
/// [`Error::SizeMismatch`] if the lengths differ, [`Error::InvalidBounds`]
/// for a lower limit above its upper limit (or NaN), [`Error::InvalidInput`]
/// for infinite limits or a non-finite or out-of-limits start or goal, and
/// [`Error::InvalidOption`] for a non-positive step or resolution.
pub fn rrt_connect(
    start: &[f64],
    goal: &[f64],
    lower: &[f64],
    upper: &[f64],
    valid: &dyn Fn(&[f64]) -> bool,
    opts: &MotionOptions,
) -> Result<Result<Waypoints, MotionFailure>> {
    check_problem(start, goal, lower, upper, opts)?;
    if !valid(start) {
        return Ok(Err(MotionFailure::StartInCollision));
    }
    if !valid(goal) {
        return Ok(Err(MotionFailure::GoalInCollision));
    }
    let res = opts.edge_resolution;
    if edge_is_valid(start, goal, res, valid) {
        return Ok(Ok(vec![start.to_vec(), goal.to_vec()]));
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(opts.seed);
    let (mut a, mut b) = (Tree::new(start), Tree::new(goal));
    let mut a_is_start = true;
    let mut q_rand = vec![0.0; start.len()];
    for _ in 0..opts.max_iterations {
        for (q, (&l, &u)) in q_rand.iter_mut().zip(lower.iter().zip(upper)) {
            *q = if u > l { rng.random_range(l..u) } else { l };
        }
        if let Extend::Advanced(i) | Extend::Reached(i) = a.extend(&q_rand, opts.step, res, valid) {
            let q_new = a.node(i).to_vec();
            let reached = loop {
                match b.extend(&q_new, opts.step, res, valid) {
                    Extend::Advanced(_) => {}
                    Extend::Reached(j) => break Some(j),
                    Extend::Trapped => break None,
                }
            };
            if let Some(j) = reached {
                // a's root … q_new, then q_new's twin in b … b's root.
                let mut path = a.to_root(i);
                path.reverse();
                path.extend(b.to_root(j).into_iter().skip(1));
                if !a_is_start {
                    path.reverse();
                }
                return Ok(Ok(path));
            }
        }
        std::mem::swap(&mut a, &mut b);
        a_is_start = !a_is_start;
    }
    Ok(Err(MotionFailure::NoPath { iterations: opts.max_iterations }))
}

/// [`rrt_connect`], then [`shortcut`] with `opts.shortcut_iterations` and
/// `opts.edge_resolution`: the usual way to get a short valid path.
///
/// # Errors
/// As [`rrt_connect`].
pub fn plan(
    start: &[f64],
    goal: &[f64],
    lower: &[f64],
    upper: &[f64],
    valid: &dyn Fn(&[f64]) -> bool,
    opts: &MotionOptions,
) -> Result<Result<Waypoints, MotionFailure>> {
    Ok(match rrt_connect(start, goal, lower, upper, valid, opts)? {
        Ok(path) => Ok(shortcut(
            &path,
            valid,
            opts.edge_resolution,
            opts.shortcut_iterations,
            opts.seed ^ 0x5eed_5eed_5eed_5eed,
        )?),
        Err(failure) => Err(failure),
    })
}

/// Shortens `path` by random shortcutting, deterministic for `seed`. Each of
/// the `iterations` attempts draws two points uniformly by arc length along
/// the path and, if they lie on different segments, replaces the path
/// between them by a straight edge, when all new edges pass [`edge_is_valid`]
/// at `resolution` and the path gets strictly shorter (Euclidean length).
///
/// So the result keeps both endpoints, is never longer than `path`, and
/// every edge it adds is valid; new waypoints lie on the old edges, so a path
/// within box joint limits stays within them.
///
/// # Errors
/// [`Error::SizeMismatch`] if the waypoints differ in length,
/// [`Error::InvalidInput`] for a non-finite waypoint, and
/// [`Error::InvalidOption`] for a non-positive `resolution`.
pub fn shortcut(
    path: &[Vec<f64>],
    valid: &dyn Fn(&[f64]) -> bool,
    resolution: f64,
    iterations: usize,
    seed: u64,
) -> Result<Waypoints> {
    check_path(path)?;
    check_positive("edge_resolution", resolution)?;
    let longest = path.windows(2).map(|w| inf_dist(&w[0], &w[1])).fold(0.0, f64::max);
    check_fine_enough("edge_resolution", resolution, longest)?;
    let mut path = path.to_vec();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    for _ in 0..iterations {
        if path.len() < 3 {
            break;
        }
        let mut cum = vec![0.0];
        for w in path.windows(2) {
            cum.push(cum[cum.len() - 1] + dist(&w[0], &w[1]));
        }
        let total = cum[cum.len() - 1];
        if !total.is_finite() {
            return Err(Error::InvalidInput("the path is too long to shortcut (its length overflows)".into()));
        }
        if total <= 0.0 {
            break;
        }
        let (s, t) = (rng.random_range(0.0..total), rng.random_range(0.0..total));
        let ((i, p), (j, q)) = (point_at(&path, &cum, s.min(t)), point_at(&path, &cum, s.max(t)));
        if i == j {
            continue;
        }
        let mut candidate: Waypoints = path[..=i].to_vec();
        for point in [p, q].into_iter().chain(path[j + 1..].iter().cloned()) {
            if candidate.last() != Some(&point) {
                candidate.push(point);
            }
        }
        if length(&candidate) < total
            && candidate[i..].windows(2).take(3).all(|w| edge_is_valid(&w[0], &w[1], resolution, valid))
        {
            path = candidate;
        }
    }
    Ok(path)
}

/// Samples of a timed trajectory: `positions[k]` at `times[k]` seconds.
#[derive(Clone, Debug, PartialEq)]
pub struct TimedPath {
    /// Sample times in seconds, strictly increasing from 0.
    pub times: Vec<f64>,
    /// The configuration at each time.
    pub positions: Vec<Vec<f64>>,
}

impl TimedPath {
    /// Total duration in seconds (the last time).
    pub fn duration(&self) -> f64 {
        self.times.last().copied().unwrap_or(0.0)
    }
}

/// Largest time between samples of [`time_parametrize`], in seconds.
pub const TIME_STEP: f64 = 0.01;

/// Times `path`: along each straight segment, one synchronised velocity
/// profile for all joints (so the arm moves on the segment), trapezoidal, or
/// triangular when the segment is too short to reach cruise speed, starting
/// and stopping at rest. It is the fastest such profile: the limiting joint
/// reaches its `max_velocity` (or accelerates at its `max_acceleration`
/// throughout). Each segment is sampled at equal times at most
/// [`TIME_STEP`] apart, and its endpoints are samples.
///
/// So between samples no joint exceeds its velocity limit (nor, therefore,
/// does the finite-difference velocity of samples); a segment of
/// displacement `d` takes at least `max_j |d_j| / max_velocity_j`. Repeated
/// waypoints are skipped. A single waypoint gives one sample at time 0.
///
/// # Errors
/// [`Error::InvalidInput`] for an empty path, a non-finite waypoint, or a
/// limit that is not positive and finite; [`Error::SizeMismatch`] if the
/// waypoints and limits differ in length.
pub fn time_parametrize(path: &[Vec<f64>], max_velocity: &[f64], max_acceleration: &[f64]) -> Result<TimedPath> {
    check_path(path)?;
    let n = path[0].len();
    for (what, limits) in [("max_velocity", max_velocity), ("max_acceleration", max_acceleration)] {
        check_len(what, limits, n)?;
        if !limits.iter().all(|&x| x > 0.0 && x.is_finite()) {
            return Err(Error::InvalidInput(format!("{what} must be positive and finite: {limits:?}")));
        }
    }
    let mut times = vec![0.0];
    let mut positions = vec![path[0].clone()];
    for w in path.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        // The segment is q(t) = a + s(t) (b - a), s from 0 to 1 with
        // |s'| ≤ v and |s''| ≤ acc, the tightest joint's limits scaled.
        let (mut v, mut acc) = (f64::INFINITY, f64::INFINITY);
        for j in 0..n {
            let d = (b[j] - a[j]).abs();
            if d > 0.0 {
                v = v.min(max_velocity[j] / d);
                acc = acc.min(max_acceleration[j] / d);
            }
        }
        if v.is_infinite() {
            continue; // a repeated waypoint
        }
        let profile = Profile::new(v, acc);
        let steps = (profile.duration / TIME_STEP).ceil().max(1.0) as usize;
        let t0 = times[times.len() - 1];
        for k in 1..=steps {
            let t = profile.duration * k as f64 / steps as f64;
            let mut q = b.clone();
            if k < steps {
                lerp_into(a, b, profile.s(t), &mut q);
            }
            times.push(if k < steps { t0 + t } else { t0 + profile.duration });
            positions.push(q);
        }
    }
    Ok(TimedPath { times, positions })
}

/// A rest-to-rest profile of s from 0 to 1 with speed ≤ `v_peak`, acceleration `acc`.
struct Profile {
    acc: f64,
    v_peak: f64,
    t_acc: f64,
    duration: f64,
}

impl Profile {
    fn new(v_max: f64, acc: f64) -> Self {
        if v_max * v_max >= acc {
            // Triangular: accelerate to half way, decelerate.
            let t_acc = (1.0 / acc).sqrt();
            Profile { acc, v_peak: acc * t_acc, t_acc, duration: 2.0 * t_acc }
        } else {
            let t_acc = v_max / acc;
            Profile { acc, v_peak: v_max, t_acc, duration: 2.0 * t_acc + (1.0 - v_max * t_acc) / v_max }
        }
    }

    fn s(&self, t: f64) -> f64 {
        let s = if t < self.t_acc {
            0.5 * self.acc * t * t
        } else if t <= self.duration - self.t_acc {
            0.5 * self.acc * self.t_acc * self.t_acc + self.v_peak * (t - self.t_acc)
        } else {
            let r = self.duration - t;
            1.0 - 0.5 * self.acc * r * r
        };
        s.clamp(0.0, 1.0)
    }
}

enum Extend {
    Trapped,
    Advanced(usize),
    Reached(usize),
}

/// An RRT: configurations stored flat, with each node's parent.
struct Tree {
    dim: usize,
    nodes: Vec<f64>,
    parent: Vec<usize>,
}

impl Tree {
    fn new(root: &[f64]) -> Self {
        Tree { dim: root.len(), nodes: root.to_vec(), parent: vec![0] }
    }

    fn node(&self, i: usize) -> &[f64] {
        &self.nodes[i * self.dim..(i + 1) * self.dim]
    }

    fn nearest(&self, q: &[f64]) -> usize {
        let d2 = |i: usize| self.node(i).iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum::<f64>();
        (0..self.parent.len()).map(|i| (d2(i), i)).min_by(|x, y| x.0.total_cmp(&y.0)).map_or(0, |(_, i)| i)
    }

    /// One step of at most `step` (2-norm) from the nearest node towards `target`.
    fn extend(&mut self, target: &[f64], step: f64, res: f64, valid: &dyn Fn(&[f64]) -> bool) -> Extend {
        let near = self.nearest(target);
        let from = self.node(near);
        let d = dist(from, target);
        let reached = d <= step;
        let mut q = target.to_vec();
        if !reached {
            lerp_into(from, target, step / d, &mut q);
            // (A step below the coordinates' rounding does not move: trapped,
            // or the connect loop would add the same node for ever.)
            if q == from {
                return Extend::Trapped;
            }
        }
        if !edge_is_valid(from, &q, res, valid) {
            return Extend::Trapped;
        }
        self.nodes.extend_from_slice(&q);
        self.parent.push(near);
        let i = self.parent.len() - 1;
        if reached { Extend::Reached(i) } else { Extend::Advanced(i) }
    }

    /// Node `i`, its parent, …, the root.
    fn to_root(&self, mut i: usize) -> Waypoints {
        let mut path = vec![self.node(i).to_vec()];
        while i != 0 {
            i = self.parent[i];
            path.push(self.node(i).to_vec());
        }
        path
    }
}

/// `out = a + t (b - a)`, kept between `a` and `b` per coordinate despite rounding.
fn lerp_into(a: &[f64], b: &[f64], t: f64, out: &mut [f64]) {
    for ((o, &x), &y) in out.iter_mut().zip(a).zip(b) {
        *o = (x + t * (y - x)).clamp(x.min(y), x.max(y));
    }
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt()
}

fn inf_dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

fn length(path: &[Vec<f64>]) -> f64 {
    path.windows(2).map(|w| dist(&w[0], &w[1])).sum()
}

/// The segment index and the point at arc length `s` (`cum`: cumulative lengths).
fn point_at(path: &[Vec<f64>], cum: &[f64], s: f64) -> (usize, Vec<f64>) {
    let i = (cum.partition_point(|&c| c <= s) - 1).min(path.len() - 2);
    let len = cum[i + 1] - cum[i];
    let mut q = path[i].clone();
    if len > 0.0 {
        lerp_into(&path[i], &path[i + 1], (s - cum[i]) / len, &mut q);
    }
    (i, q)
}

fn check_len(what: &str, x: &[f64], expected: usize) -> Result<()> {
    if x.len() != expected {
        return Err(Error::SizeMismatch { what: what.into(), expected, got: x.len() });
    }
    Ok(())
}

fn check_positive(name: &'static str, value: f64) -> Result<()> {
    if !(value > 0.0 && value.is_finite()) {
        return Err(Error::InvalidOption { name, value });
    }
    Ok(())
}

fn check_path(path: &[Vec<f64>]) -> Result<()> {
    let Some(first) = path.first() else {
        return Err(Error::InvalidInput("the path has no waypoints".into()));
    };
    for (k, q) in path.iter().enumerate() {
        check_len(&format!("waypoint {k}"), q, first.len())?;
        if !q.iter().all(|x| x.is_finite()) {
            return Err(Error::InvalidInput(format!("waypoint {k} is not finite: {q:?}")));
        }
    }
    Ok(())
}

fn check_problem(start: &[f64], goal: &[f64], lower: &[f64], upper: &[f64], opts: &MotionOptions) -> Result<()> {
    let n = start.len();
    check_len("goal", goal, n)?;
    check_len("lower", lower, n)?;
    check_len("upper", upper, n)?;
    for (index, (&l, &u)) in lower.iter().zip(upper).enumerate() {
        if l.is_nan() || u.is_nan() || l > u {
            return Err(Error::InvalidBounds { what: "joint limits".into(), index, lower: l, upper: u });
        }
        if !(u - l).is_finite() {
            return Err(Error::InvalidInput(format!(
                "joint limits {index} ([{l}, {u}]) are infinite or too wide to sample"
            )));
        }
    }
    for (what, q) in [("start", start), ("goal", goal)] {
        if !q.iter().all(|x| x.is_finite()) {
            return Err(Error::InvalidInput(format!("{what} is not finite: {q:?}")));
        }
        if q.iter().zip(lower.iter().zip(upper)).any(|(x, (l, u))| x < l || x > u) {
            return Err(Error::InvalidInput(format!("{what} is outside the joint limits: {q:?}")));
        }
    }
    check_options(lower, upper, opts)
}

/// Checks `opts` for a search within `lower..=upper` (as [`rrt_connect`]
/// and [`plan`] do): a step and edge resolution finite and > 0, and not so
/// fine that one edge across the limits would take more than 10⁷ of them.
///
/// # Errors
/// [`Error::InvalidOption`] for a non-positive or non-finite value,
/// [`Error::InvalidInput`] for one too fine.
pub fn check_options(lower: &[f64], upper: &[f64], opts: &MotionOptions) -> Result<()> {
    check_positive("step", opts.step)?;
    check_positive("edge_resolution", opts.edge_resolution)?;
    let widest = lower.iter().zip(upper).map(|(l, u)| u - l).fold(0.0, f64::max);
    check_fine_enough("edge_resolution", opts.edge_resolution, widest)?;
    check_fine_enough("step", opts.step, widest * (lower.len() as f64).sqrt())
}

/// The most checks (or steps) one edge across the whole space may take:
/// a resolution finer than that would run for hours, or for ever once
/// `span / resolution` saturates `usize`.
const MAX_EDGE_CHECKS: f64 = 1e7;

fn check_fine_enough(name: &str, value: f64, span: f64) -> Result<()> {
    // (An infinite span is refused by its own check.)
    if span.is_finite() && span / value > MAX_EDGE_CHECKS {
        return Err(Error::InvalidInput(format!(
            "{name} {value} is too fine: crossing {span} takes {:.1e} of them, more than {MAX_EDGE_CHECKS:.0e}",
            span / value
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::VecDeque;

    /// Axis-aligned boxes `[xmin, ymin, xmax, ymax]`, grown by `margin`.
    fn boxes_free(boxes: &[[f64; 4]], margin: f64) -> impl Fn(&[f64]) -> bool + use<> {
        let boxes = boxes.to_vec();
        move |q: &[f64]| {
            !boxes.iter().any(|b| {
                q[0] >= b[0] - margin && q[0] <= b[2] + margin && q[1] >= b[1] - margin && q[1] <= b[3] + margin
            })
        }
    }

    const LO: [f64; 2] = [0.0, 0.0];
    const HI: [f64; 2] = [1.0, 1.0];
    const WALL_WITH_GAP: [[f64; 4]; 2] = [[0.45, 0.0, 0.55, 0.4], [0.45, 0.6, 0.55, 1.0]];
    /// On either side of the wall, low, so the direct edge hits it.
    const START: [f64; 2] = [0.1, 0.1];
    const GOAL: [f64; 2] = [0.9, 0.2];

    /// The planner checks with a margin of one resolution; then every point
    /// of its edges is at least half a resolution clear, which a 10× finer
    /// check with a slightly smaller margin must confirm.
    fn assert_valid_path(path: &[Vec<f64>], start: &[f64], goal: &[f64], boxes: &[[f64; 4]], res: f64) {
        assert_eq!(path.first().map(Vec::as_slice), Some(start));
        assert_eq!(path.last().map(Vec::as_slice), Some(goal));
        for q in path {
            assert!(q.iter().zip(LO.iter().zip(&HI)).all(|(x, (l, u))| l <= x && x <= u), "{q:?} out of bounds");
        }
        let strict = boxes_free(boxes, 0.49 * res);
        for w in path.windows(2) {
            assert!(edge_is_valid(&w[0], &w[1], res / 10.0, &strict), "edge {:?} → {:?} collides", w[0], w[1]);
        }
    }

    fn opts(max_iterations: usize, seed: u64) -> MotionOptions {
        MotionOptions { max_iterations, seed, ..MotionOptions::default() }
    }

    /// Brute force: 4-connected BFS over an `m × m` lattice of cell centres.
    fn lattice_connected(valid: &dyn Fn(&[f64]) -> bool, start: &[f64], goal: &[f64], m: usize) -> bool {
        let point = |i: usize, j: usize| [(i as f64 + 0.5) / m as f64, (j as f64 + 0.5) / m as f64];
        let cell = |q: &[f64]| ((q[0] * m as f64) as usize, (q[1] * m as f64) as usize);
        let free: Vec<bool> = (0..m * m).map(|k| valid(&point(k / m, k % m))).collect();
        let (s, g) = (cell(start), cell(goal));
        assert!(free[s.0 * m + s.1] && free[g.0 * m + g.1]);
        let mut seen = vec![false; m * m];
        let mut queue = VecDeque::from([s]);
        seen[s.0 * m + s.1] = true;
        while let Some((i, j)) = queue.pop_front() {
            if (i, j) == g {
                return true;
            }
            let next = [(i.wrapping_sub(1), j), (i + 1, j), (i, j.wrapping_sub(1)), (i, j + 1)];
            for (a, b) in next {
                if a < m && b < m && free[a * m + b] && !seen[a * m + b] {
                    seen[a * m + b] = true;
                    queue.push_back((a, b));
                }
            }
        }
        false
    }

    #[test]
    fn wall_with_gap() {
        let res = MotionOptions::default().edge_resolution;
        let valid = boxes_free(&WALL_WITH_GAP, res);
        let (start, goal) = (START, GOAL);
        let path = rrt_connect(&start, &goal, &LO, &HI, &valid, &opts(5000, 1)).unwrap().unwrap();
        assert!(path.len() > 2, "the direct edge crosses the wall");
        assert_valid_path(&path, &start, &goal, &WALL_WITH_GAP, res);
    }

    #[test]
    fn direct_edge_first() {
        let valid = |_: &[f64]| true;
        let path = rrt_connect(&[0.1, 0.2], &[0.8, 0.9], &LO, &HI, &valid, &opts(10, 0)).unwrap().unwrap();
        assert_eq!(path, vec![vec![0.1, 0.2], vec![0.8, 0.9]]);
    }

    #[test]
    fn agrees_with_bfs_on_grid_worlds() {
        const N: usize = 8; // 8 × 8 cells, 30 % blocked
        let res = MotionOptions::default().edge_resolution;
        let (mut connected, mut disconnected) = (0, 0);
        for seed in 0..48u64 {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
            let (s, g) =
                ((rng.random_range(0..N), rng.random_range(0..N)), (rng.random_range(0..N), rng.random_range(0..N)));
            if s == g {
                continue;
            }
            let boxes: Vec<[f64; 4]> = (0..N * N)
                .map(|k| (k / N, k % N))
                .filter(|&c| c != s && c != g && rng.random_bool(0.3))
                .map(|(i, j)| {
                    let h = 1.0 / N as f64;
                    [i as f64 * h, j as f64 * h, (i + 1) as f64 * h, (j + 1) as f64 * h]
                })
                .collect();
            let centre = |c: (usize, usize)| [(c.0 as f64 + 0.5) / N as f64, (c.1 as f64 + 0.5) / N as f64];
            let (start, goal) = (centre(s), centre(g));
            let valid = boxes_free(&boxes, res);
            let bfs = lattice_connected(&valid, &start, &goal, 160);
            match rrt_connect(&start, &goal, &LO, &HI, &valid, &opts(2000, seed)).unwrap() {
                Ok(path) => {
                    assert!(bfs, "seed {seed}: a path where BFS finds none");
                    assert_valid_path(&path, &start, &goal, &boxes, res);
                    connected += 1;
                }
                Err(failure) => {
                    assert_eq!(failure, MotionFailure::NoPath { iterations: 2000 });
                    assert!(!bfs, "seed {seed}: BFS finds a path, RRT-Connect does not");
                    disconnected += 1;
                }
            }
        }
        assert!(connected > 0 && disconnected > 0, "{connected} connected, {disconnected} disconnected worlds");
    }

    #[test]
    fn closed_wall_gives_no_path() {
        let wall = [[0.45, 0.0, 0.55, 1.0]];
        let valid = boxes_free(&wall, 0.02);
        let (start, goal) = ([0.1, 0.5], [0.9, 0.5]);
        assert!(!lattice_connected(&valid, &start, &goal, 100));
        let outcome = rrt_connect(&start, &goal, &LO, &HI, &valid, &opts(200, 3)).unwrap();
        assert_eq!(outcome, Err(MotionFailure::NoPath { iterations: 200 }));
    }

    #[test]
    fn start_or_goal_in_collision() {
        let valid = boxes_free(&WALL_WITH_GAP, 0.02);
        let o = opts(100, 0);
        assert_eq!(
            rrt_connect(&[0.5, 0.1], &[0.9, 0.9], &LO, &HI, &valid, &o),
            Ok(Err(MotionFailure::StartInCollision))
        );
        assert_eq!(
            rrt_connect(&[0.1, 0.1], &[0.5, 0.9], &LO, &HI, &valid, &o),
            Ok(Err(MotionFailure::GoalInCollision))
        );
    }

    #[test]
    fn deterministic_for_a_seed() {
        let valid = boxes_free(&WALL_WITH_GAP, 0.02);
        let run = |seed| plan(&START, &GOAL, &LO, &HI, &valid, &opts(5000, seed)).unwrap().unwrap();
        assert_eq!(run(7), run(7));
    }

    #[test]
    fn seven_dof_around_a_ball() {
        let (lo, hi) = (vec![-3.0; 7], vec![3.0; 7]);
        let (start, goal) = (vec![-1.0; 7], vec![1.0; 7]);
        let valid = |q: &[f64]| q.iter().map(|x| x * x).sum::<f64>() > 0.8f64.powi(2);
        let path = plan(&start, &goal, &lo, &hi, &valid, &opts(5000, 2)).unwrap().unwrap();
        assert_eq!((path[0].as_slice(), path[path.len() - 1].as_slice()), (&start[..], &goal[..]));
        for w in path.windows(2) {
            assert!(edge_is_valid(&w[0], &w[1], 0.002, &valid));
        }
        assert!(path.iter().flatten().all(|x| x.abs() <= 3.0));
    }

    #[test]
    fn shortcut_shortens_and_stays_valid() {
        let res = 0.02;
        let valid = boxes_free(&WALL_WITH_GAP, res);
        let (start, goal) = (START, GOAL);
        let raw = rrt_connect(&start, &goal, &LO, &HI, &valid, &opts(5000, 4)).unwrap().unwrap();
        let short = shortcut(&raw, &valid, res, 200, 5).unwrap();
        assert!(length(&short) <= length(&raw) + 1e-12);
        assert_valid_path(&short, &start, &goal, &WALL_WITH_GAP, res);
        // Round the gap's (inflated) corners, the shortest path is about 1.0 long.
        assert!(length(&short) < 1.15, "length {}", length(&short));

        // In free space a zigzag becomes nearly straight.
        let zigzag: Waypoints = (0..=10).map(|k| vec![k as f64 / 10.0, if k % 2 == 0 { 0.2 } else { 0.8 }]).collect();
        let free = |_: &[f64]| true;
        let straight = shortcut(&zigzag, &free, res, 200, 6).unwrap();
        assert_eq!((straight[0].clone(), straight[straight.len() - 1].clone()), (vec![0.0, 0.2], vec![1.0, 0.2]));
        assert!(length(&straight) < 1.05, "length {}", length(&straight));
    }

    fn check_timing(path: &[Vec<f64>], vmax: &[f64], amax: &[f64]) -> TimedPath {
        let timed = time_parametrize(path, vmax, amax).unwrap();
        assert_eq!(timed.times.len(), timed.positions.len());
        assert_eq!(timed.times[0], 0.0);
        assert_eq!(timed.positions.first(), path.first());
        assert_eq!(timed.positions.last(), path.last());
        for (k, w) in timed.times.windows(2).enumerate() {
            let dt = w[1] - w[0];
            assert!(dt > 0.0 && dt <= TIME_STEP * (1.0 + 1e-9), "dt {dt}");
            for (j, &limit) in vmax.iter().enumerate() {
                let v = (timed.positions[k + 1][j] - timed.positions[k][j]).abs() / dt;
                assert!(v <= limit * (1.0 + 1e-9), "joint {j} at {}: {v} > {limit}", w[0]);
            }
        }
        // At rest at both ends: the first and last steps are accelerations from/to 0.
        let n = timed.times.len();
        for (a, b) in [(0, 1), (n - 2, n - 1)] {
            let dt = timed.times[b] - timed.times[a];
            for (j, &limit) in amax.iter().enumerate() {
                let v = (timed.positions[b][j] - timed.positions[a][j]).abs() / dt;
                assert!(v <= limit * dt * (1.0 + 1e-9), "joint {j} not at rest: {v}");
            }
        }
        timed
    }

    #[test]
    fn time_single_segment() {
        // 1 joint, v = a = 1: 1 rad is a triangle just touching v (T = 2),
        // 0.25 rad a triangle (T = 2 √0.25 = 1), 3 rad a trapezoid (T = 1 + 3 = 4).
        for (d, expected) in [(1.0, 2.0), (0.25, 1.0), (3.0, 4.0)] {
            let timed = check_timing(&[vec![0.0], vec![d]], &[1.0], &[1.0]);
            assert!((timed.duration() - expected).abs() < 1e-12, "{d}: {}", timed.duration());
        }
        // Several joints: the slowest bounds the time.
        let (vmax, amax) = ([1.0, 0.5, 2.0], [2.0, 1.0, 4.0]);
        let path = [vec![0.0, 0.0, 0.0], vec![1.5, 1.0, -2.0]];
        let timed = check_timing(&path, &vmax, &amax);
        let bound = (0..3).map(|j| (path[1][j] - path[0][j]).abs() / vmax[j]).fold(0.0, f64::max);
        assert!(timed.duration() >= bound);
        // Synchronised: every sample lies on the segment.
        for q in &timed.positions {
            let s = q[0] / 1.5;
            assert!((q[1] - s).abs() < 1e-12 && (q[2] + 2.0 * s).abs() < 1e-12);
        }
    }

    #[test]
    fn time_seven_dof_path() {
        let vmax = [1.71, 1.71, 1.75, 2.27, 2.44, 3.0, 3.0];
        let amax = [5.0, 5.0, 5.0, 7.0, 8.0, 10.0, 10.0];
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        let mut path: Waypoints = (0..6).map(|_| (0..7).map(|_| rng.random_range(-2.0..2.0)).collect()).collect();
        path.insert(3, path[2].clone()); // a repeated waypoint is skipped
        path.push(path[path.len() - 1].iter().map(|x| x + 1e-3).collect()); // a tiny last segment
        let timed = check_timing(&path, &vmax, &amax);
        let bound: f64 =
            path.windows(2).map(|w| (0..7).map(|j| (w[1][j] - w[0][j]).abs() / vmax[j]).fold(0.0, f64::max)).sum();
        assert!(timed.duration() >= bound);
        // Every waypoint is a sample (each segment starts and stops at rest).
        for q in &path {
            assert!(timed.positions.contains(q));
        }
        assert_eq!(time_parametrize(&path[..1], &vmax, &amax).unwrap().times, vec![0.0]);
    }

    #[test]
    fn misuse_is_an_error() {
        let valid = |_: &[f64]| true;
        let o = MotionOptions::default();
        let err = |r: Result<Result<Waypoints, MotionFailure>>| r.unwrap_err();
        assert!(matches!(err(rrt_connect(&[0.1], &[0.9, 0.9], &LO, &HI, &valid, &o)), Error::SizeMismatch { .. }));
        assert!(matches!(
            err(rrt_connect(&[0.1, 0.1], &[0.9, 0.9], &LO[..1], &HI, &valid, &o)),
            Error::SizeMismatch { .. }
        ));
        assert!(matches!(
            err(rrt_connect(&[f64::NAN, 0.1], &[0.9, 0.9], &LO, &HI, &valid, &o)),
            Error::InvalidInput(_)
        ));
        assert!(matches!(err(rrt_connect(&[0.1, 0.1], &[0.9, 1.5], &LO, &HI, &valid, &o)), Error::InvalidInput(_)));
        assert!(matches!(
            err(rrt_connect(&[0.1, 0.1], &[0.9, 0.9], &HI, &LO, &valid, &o)),
            Error::InvalidBounds { .. }
        ));
        let lo_nan = [0.0, f64::NAN];
        assert!(matches!(
            err(rrt_connect(&[0.1, 0.1], &[0.9, 0.9], &lo_nan, &HI, &valid, &o)),
            Error::InvalidBounds { .. }
        ));
        let bad = MotionOptions { step: 0.0, ..MotionOptions::default() };
        assert!(matches!(
            err(rrt_connect(&[0.1, 0.1], &[0.9, 0.9], &LO, &HI, &valid, &bad)),
            Error::InvalidOption { .. }
        ));

        // A step or resolution so fine that one edge takes more than 10⁷
        // of them: refused (at 1e-300, `n` saturated usize).
        for fine in [
            MotionOptions { step: 1e-9, ..MotionOptions::default() },
            MotionOptions { edge_resolution: 1e-300, ..MotionOptions::default() },
        ] {
            let e = err(rrt_connect(&[0.1, 0.1], &[0.9, 0.9], &LO, &HI, &valid, &fine));
            assert!(e.to_string().contains("too fine"), "{e}");
        }
        assert!(shortcut(&[vec![0.0], vec![1.0], vec![0.0]], &valid, 1e-300, 10, 0).is_err());
        // Joint values around 1e10, where a step of 1e-6 is below their
        // rounding: the trees cannot grow, a failure after the iterations
        // (the connect loop added the same node for ever).
        let (lo, hi) = ([1e10, 1e10], [1e10 + 1.0, 1e10 + 1.0]);
        let wall = |q: &[f64]| (q[0] - 1e10 - 0.5).abs() > 0.1;
        let stuck = MotionOptions { step: 1e-6, max_iterations: 50, ..MotionOptions::default() };
        let r = rrt_connect(&[lo[0] + 0.1, lo[1] + 0.1], &[lo[0] + 0.9, lo[1] + 0.9], &lo, &hi, &wall, &stuck);
        assert!(matches!(r, Ok(Err(_))), "{r:?}");

        // Limits of ±f64::MAX are finite, but their width is not: rand
        // panicked drawing in them.
        let wide = [-f64::MAX, f64::MAX];
        let e = err(rrt_connect(&[0.1, 0.1], &[0.9, 0.9], &[0.0, wide[0]], &[1.0, wide[1]], &|_: &[f64]| false, &o));
        assert!(e.to_string().contains("too wide to sample"), "{e}");
        // So is a path whose length overflows.
        let far = vec![vec![-1e308], vec![1e308], vec![-1e308]];
        assert!(matches!(shortcut(&far, &valid, 0.02, 10, 0), Err(Error::InvalidInput(_))));

        let ragged = vec![vec![0.0, 0.0], vec![1.0]];
        assert!(matches!(shortcut(&ragged, &valid, 0.02, 10, 0), Err(Error::SizeMismatch { .. })));
        assert!(matches!(shortcut(&[vec![f64::NAN]], &valid, 0.02, 10, 0), Err(Error::InvalidInput(_))));
        assert!(matches!(shortcut(&[vec![0.0]], &valid, 0.0, 10, 0), Err(Error::InvalidOption { .. })));
        let path = vec![vec![0.0, 0.0], vec![1.0, 1.0]];
        assert!(matches!(time_parametrize(&path, &[1.0], &[1.0, 1.0]), Err(Error::SizeMismatch { .. })));
        assert!(matches!(time_parametrize(&path, &[1.0, 0.0], &[1.0, 1.0]), Err(Error::InvalidInput(_))));
        assert!(matches!(time_parametrize(&[], &[], &[]), Err(Error::InvalidInput(_))));
        assert!(matches!(time_parametrize(&ragged, &[1.0, 1.0], &[1.0, 1.0]), Err(Error::SizeMismatch { .. })));
        assert!(!edge_is_valid(&[0.0, f64::NAN], &[1.0, 1.0], 0.1, &valid));
    }

    #[test]
    fn edge_check_samples_densely() {
        // A thin slab at x ∈ [0.501, 0.503]: caught at resolution 0.001, not 0.1.
        let valid = |q: &[f64]| !(0.501..=0.503).contains(&q[0]);
        assert!(!edge_is_valid(&[0.0, 0.0], &[1.0, 0.3], 0.001, &valid));
        assert!(edge_is_valid(&[0.0, 0.0], &[1.0, 0.3], 0.1, &valid));
        assert!(!edge_is_valid(&[0.502, 0.0], &[0.502, 0.0], 0.1, &valid));
    }
}
