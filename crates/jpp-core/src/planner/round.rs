//! A round object's unseen back, from its seen side: one vertical axis and
//! a radius per band of height, fitted to the seen points (a can, a
//! cylinder), and the circles completed around that axis.
//!
//! The planner otherwise mirrors the seen cloud through the centre of its
//! box. For a round object seen clearly that centre is the axis to a
//! millimetre. Where clutter hides part of the near side, the box is short
//! on that side, its centre is off (8 mm in one of jpp-sim's clutter-pack
//! scenes), and the mirror image leaves a slice of the back out. The
//! circles' common centre does not depend on how much of the arc was seen.
//! Where the seen side is not round within the tolerance (a box, an L, a
//! bottle's stepped shoulders, a mug's handle in view), there is no fit,
//! and the planner mirrors through the box's centre.

use nalgebra::{DMatrix, DVector, Point3};

/// Fewest seen points a band needs to get its own radius.
const BAND_POINTS: usize = 6;
/// Fewest side points a fit needs in all.
const FIT_POINTS: usize = 24;
/// Least share of the side points that must lie on the circles.
const INLIER_SHARE: f64 = 0.9;
/// Least angle around the axis the inliers must cover (radians).
const MIN_SPAN: f64 = std::f64::consts::FRAC_PI_4;
/// How far the seen arc must bulge from its chord (its sagitta), in
/// tolerances: a flat face fits a wide circle over a short arc as well as
/// it fits a line, a cylinder's side bulges by centimetres.
const MIN_BULGE: f64 = 3.0;
/// The widest gap (radians around the axis) between a band's seen points
/// and their mirror images that the completion leaves open. In jpp-sim one
/// clear view of a can leaves up to about 30° at each silhouette in most
/// 1 cm bands (the grazing side returns few points), which the mirror
/// never filled; clutter hiding part of the near side left 95–115°.
const HOLE: f64 = std::f64::consts::FRAC_PI_4;
/// Gauss–Newton steps of the geometric fit.
const STEPS: usize = 8;

/// One band of height of a round fit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Band {
    /// Lowest and highest seen z on its circle (world, metres).
    pub z: [f64; 2],
    /// Its radius about the axis (metres).
    pub radius: f64,
}

/// A vertical axis the seen side of an object wraps around.
#[derive(Clone, Debug, PartialEq)]
pub struct RoundFit {
    /// The axis (world x, y).
    pub centre: [f64; 2],
    /// The bands with enough seen points, bottom up.
    pub bands: Vec<Band>,
    /// RMS distance of the inliers from their band's circle (metres).
    pub rms: f64,
    /// Share of the side points within the outlier distance.
    pub inliers: f64,
    /// Angle around the axis the inliers cover (radians).
    pub span: f64,
}

impl RoundFit {
    /// Fits concentric circles, one per band of height `band`, to the
    /// object cloud's side: every point but those within `band` of its top
    /// (a lid seen from above lies inside its circle). Bands with fewer
    /// than a few points are left out. A fit whose inliers (within
    /// 3 × `tolerance`) are fewer than 90 % of the side, lie more than
    /// `tolerance` RMS off their circle, cover less than an eighth of a
    /// turn, or bulge from their chord by less than 3 × `tolerance`, is not
    /// round: `None`.
    pub fn fit(cloud: &[Point3<f64>], band: f64, tolerance: f64) -> Option<Self> {
        if band.is_nan() || tolerance.is_nan() || band <= 0.0 || tolerance <= 0.0 || cloud.is_empty() {
            return None;
        }
        let top = cloud.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max) - band;
        let bottom = cloud.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        let level = |z: f64| ((z - bottom) / band).floor() as usize;
        let side: Vec<&Point3<f64>> = cloud.iter().filter(|p| p.z < top).collect();
        let mut count = vec![0usize; side.iter().map(|p| level(p.z) + 1).max().unwrap_or(0)];
        for p in &side {
            count[level(p.z)] += 1;
        }
        // Compact band indices of the levels kept.
        let mut index = vec![usize::MAX; count.len()];
        let mut kept = 0;
        for (l, &n) in count.iter().enumerate() {
            if n >= BAND_POINTS {
                index[l] = kept;
                kept += 1;
            }
        }
        let points: Vec<([f64; 2], usize, f64)> = side
            .iter()
            .filter(|p| index[level(p.z)] != usize::MAX)
            .map(|p| ([p.x, p.y], index[level(p.z)], p.z))
            .collect();
        if kept == 0 || points.len() < FIT_POINTS {
            return None;
        }
        let mut u = kasa(&points, kept)?;
        let mut inlier = vec![true; points.len()];
        for round in 0..2 {
            u = gauss_newton(&points, &inlier, kept, u)?;
            if round == 0 {
                for (keep, (q, b, _)) in inlier.iter_mut().zip(&points) {
                    *keep = residual(&u, q, *b).abs() <= 3.0 * tolerance;
                }
            }
        }
        let n_in = inlier.iter().filter(|&&k| k).count();
        let on: Vec<&([f64; 2], usize, f64)> =
            points.iter().zip(&inlier).filter(|(_, k)| **k).map(|(p, _)| p).collect();
        if on.is_empty() {
            return None;
        }
        let rms = (on.iter().map(|(q, b, _)| residual(&u, q, *b).powi(2)).sum::<f64>() / on.len() as f64).sqrt();
        let mut angles: Vec<f64> = on.iter().map(|(q, _, _)| (q[1] - u[1]).atan2(q[0] - u[0])).collect();
        angles.sort_by(f64::total_cmp);
        let widest_gap = angles
            .windows(2)
            .map(|w| w[1] - w[0])
            .chain(std::iter::once(angles[0] + std::f64::consts::TAU - angles[angles.len() - 1]))
            .fold(0.0, f64::max);
        let span = std::f64::consts::TAU - widest_gap;
        let mut bands: Vec<Band> =
            (0..kept).map(|b| Band { z: [f64::INFINITY, f64::NEG_INFINITY], radius: u[2 + b] }).collect();
        for (_, b, z) in &on {
            bands[*b].z = [bands[*b].z[0].min(*z), bands[*b].z[1].max(*z)];
        }
        let inliers = n_in as f64 / points.len() as f64;
        let radius = bands.iter().map(|b| b.radius).sum::<f64>() / kept as f64;
        let bulge = radius * (1.0 - (0.5 * span.min(std::f64::consts::PI)).cos());
        let round = rms <= tolerance
            && inliers >= INLIER_SHARE
            && span >= MIN_SPAN
            && bulge >= MIN_BULGE * tolerance
            && bands.iter().all(|b| b.radius.is_finite() && b.radius > 0.0 && b.z[0] <= b.z[1]);
        round.then(|| Self { centre: [u[0], u[1]], bands, rms, inliers, span })
    }

    /// The guessed back: the cloud mirrored through the fitted axis (where
    /// the planner otherwise mirrors through its box's centre), and each
    /// band's circle where the seen points of the band and their mirror
    /// images leave more than 45° of it uncovered (`HOLE`): the side
    /// clutter hid, and its mirror image, rather than the strip at each
    /// silhouette that a view grazes (left open, as the box's mirror
    /// leaves it). Points at most `step` apart along the circle and up the
    /// band.
    pub fn completion(&self, cloud: &[Point3<f64>], step: f64) -> Vec<Point3<f64>> {
        use std::f64::consts::{PI, TAU};
        let [cx, cy] = self.centre;
        let mut out: Vec<Point3<f64>> = mirrored(cloud, self.centre).collect();
        for band in &self.bands {
            // Angles of the band's seen side and of its mirror image.
            let mut covered: Vec<f64> = cloud
                .iter()
                .filter(|p| p.z >= band.z[0] && p.z <= band.z[1])
                .filter(|p| ((p.x - cx).hypot(p.y - cy) - band.radius).abs() <= step)
                .flat_map(|p| {
                    let t = (p.y - cy).atan2(p.x - cx);
                    [t, if t > 0.0 { t - PI } else { t + PI }]
                })
                .collect();
            covered.sort_by(f64::total_cmp);
            // The gaps between them wider than HOLE, as (start, end) with
            // start < end ≤ start + 2π; no seen point: the whole circle.
            let gaps: Vec<(f64, f64)> = match (covered.first(), covered.last()) {
                (Some(&first), Some(&last)) => covered
                    .windows(2)
                    .map(|w| (w[0], w[1]))
                    .chain(std::iter::once((last, first + TAU)))
                    .filter(|(a, b)| b - a > HOLE)
                    .collect(),
                _ => vec![(-PI, PI)],
            };
            let open = |t: f64| gaps.iter().any(|&(a, b)| a + (t - a).rem_euclid(TAU) < b);
            let around = ((TAU * band.radius / step).ceil() as usize).max(8);
            let up = ((band.z[1] - band.z[0]) / step).ceil() as usize;
            for a in 0..around {
                let t = -PI + TAU * a as f64 / around as f64;
                if !open(t) {
                    continue;
                }
                for k in 0..=up {
                    let z =
                        if up == 0 { band.z[0] } else { band.z[0] + (band.z[1] - band.z[0]) * k as f64 / up as f64 };
                    out.push(Point3::new(cx + band.radius * t.cos(), cy + band.radius * t.sin(), z));
                }
            }
        }
        out
    }
}

/// `cloud` mirrored through the vertical axis at `centre` (world x, y):
/// each point turned half a turn about it.
pub(crate) fn mirrored(cloud: &[Point3<f64>], centre: [f64; 2]) -> impl Iterator<Item = Point3<f64>> + '_ {
    cloud.iter().map(move |p| Point3::new(2.0 * centre[0] - p.x, 2.0 * centre[1] - p.y, p.z))
}

/// Signed distance of `q` (x, y) from band `b`'s circle in `u` = (cx, cy,
/// r₀, r₁, …).
fn residual(u: &DVector<f64>, q: &[f64; 2], b: usize) -> f64 {
    (q[0] - u[0]).hypot(q[1] - u[1]) - u[2 + b]
}

/// Adds one row of a least-squares problem in (cx, cy, r₀, r₁, …) to its
/// normal equations: `row` holds its entries at cx, cy and band `b`'s
/// unknown (the others are 0), `rhs` its right-hand side.
fn add_row(normal: &mut DMatrix<f64>, rhs: &mut DVector<f64>, row: [f64; 3], b: usize, value: f64) {
    let at = [0, 1, 2 + b];
    for (i, &ri) in at.iter().zip(&row) {
        for (j, &rj) in at.iter().zip(&row) {
            normal[(*i, *j)] += ri * rj;
        }
        rhs[*i] += ri * value;
    }
}

/// The algebraic (Kåsa) fit as the start: x² + y² = 2 cx x + 2 cy y + d_b,
/// linear in (cx, cy, d_b), with r_b² = d_b + cx² + cy². Solved about the
/// points' mean, for conditioning.
fn kasa(points: &[([f64; 2], usize, f64)], bands: usize) -> Option<DVector<f64>> {
    let n = points.len() as f64;
    let m = points.iter().fold([0.0, 0.0], |a, (q, _, _)| [a[0] + q[0] / n, a[1] + q[1] / n]);
    let dim = 2 + bands;
    let (mut ata, mut atb) = (DMatrix::<f64>::zeros(dim, dim), DVector::<f64>::zeros(dim));
    for (q, b, _) in points {
        let (x, y) = (q[0] - m[0], q[1] - m[1]);
        add_row(&mut ata, &mut atb, [2.0 * x, 2.0 * y, 1.0], *b, x * x + y * y);
    }
    let s = ata.cholesky()?.solve(&atb);
    let mut u = DVector::<f64>::zeros(dim);
    u[0] = s[0] + m[0];
    u[1] = s[1] + m[1];
    for b in 0..bands {
        let r2 = s[2 + b] + s[0] * s[0] + s[1] * s[1];
        if r2.is_nan() || r2 <= 0.0 {
            return None;
        }
        u[2 + b] = r2.sqrt();
    }
    Some(u)
}

/// Gauss–Newton on the geometric distances of the `use_`d points from
/// their circles, from `u`.
fn gauss_newton(
    points: &[([f64; 2], usize, f64)],
    use_: &[bool],
    bands: usize,
    mut u: DVector<f64>,
) -> Option<DVector<f64>> {
    let dim = 2 + bands;
    for _ in 0..STEPS {
        let (mut jtj, mut jte) = (DMatrix::<f64>::zeros(dim, dim), DVector::<f64>::zeros(dim));
        for ((q, b, _), _) in points.iter().zip(use_).filter(|(_, k)| **k) {
            let (dx, dy) = (q[0] - u[0], q[1] - u[1]);
            let d = dx.hypot(dy);
            if d < 1e-9 {
                continue;
            }
            add_row(&mut jtj, &mut jte, [-dx / d, -dy / d, -1.0], *b, d - u[2 + b]);
        }
        let step = jtj.cholesky()?.solve(&(-jte));
        u += &step;
        if !u.iter().all(|v| v.is_finite()) {
            return None;
        }
        if step.norm() < 1e-9 {
            break;
        }
    }
    Some(u)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::Xoshiro256PlusPlus;
    use rand::{RngExt, SeedableRng};

    /// What a camera at `eye` sees of a vertical cylinder (centre `c`,
    /// radius `r`, from z = 0 to `h`): its side where it faces the camera
    /// and its top, at `step`, with depth noise `noise` along the ray.
    fn seen_cylinder(eye: Point3<f64>, c: [f64; 2], r: f64, h: f64, step: f64, noise: f64) -> Vec<Point3<f64>> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        let mut out = Vec::new();
        let mut push = |p: Point3<f64>| {
            let ray = (p - eye).normalize();
            out.push(p + ray * rng.random_range(-noise..=noise));
        };
        let around = (std::f64::consts::TAU * r / step).ceil() as usize;
        for a in 0..around {
            let t = std::f64::consts::TAU * a as f64 / around as f64;
            let (nx, ny) = (t.cos(), t.sin());
            let mut z = 0.0;
            while z <= h {
                let p = Point3::new(c[0] + r * nx, c[1] + r * ny, z);
                // Facing the camera: the outward normal points towards it.
                if nx * (eye.x - p.x) + ny * (eye.y - p.y) > 0.0 {
                    push(p);
                }
                z += step;
            }
        }
        if eye.z > h {
            let mut x = -r;
            while x <= r {
                let mut y = -r;
                while y <= r {
                    if x.hypot(y) <= r {
                        push(Point3::new(c[0] + x, c[1] + y, h));
                    }
                    y += step;
                }
                x += step;
            }
        }
        out
    }

    /// A cylinder seen from one side gets its axis and radius back within
    /// the noise, whether its top is seen or not, and whether or not half
    /// its seen side is hidden; the box of what was seen is centred up to
    /// a centimetre nearer the camera.
    #[test]
    fn a_cylinders_axis_and_radius_come_from_its_seen_side() {
        let (c, r) = ([0.7, 0.05], 0.0376);
        for (eye, h) in [(Point3::new(0.2, -0.1, 0.5), 0.093), (Point3::new(0.1, 0.3, 0.2), 0.25)] {
            let cloud = seen_cylinder(eye, c, r, h, 0.003, 0.001);
            // Hide the part of the near side left of the view's centre line.
            let view = [c[0] - eye.x, c[1] - eye.y];
            let half: Vec<Point3<f64>> =
                cloud.iter().filter(|p| view[0] * (p.y - c[1]) - view[1] * (p.x - c[0]) > -0.01).copied().collect();
            for seen in [&cloud, &half] {
                let fit = RoundFit::fit(seen, 0.01, 0.0015).expect("a cylinder is round");
                let off = (fit.centre[0] - c[0]).hypot(fit.centre[1] - c[1]);
                assert!(off < 0.002, "axis {:?} is {off} m off", fit.centre);
                for b in &fit.bands {
                    assert!((b.radius - r).abs() < 0.002, "radius {} against {r}", b.radius);
                }
                assert!(fit.rms < 0.001, "{}", fit.rms);
                let (lo, hi) = seen.iter().fold(([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]), |(lo, hi), p| {
                    ([lo[0].min(p.x), lo[1].min(p.y)], [hi[0].max(p.x), hi[1].max(p.y)])
                });
                let boxed = (0.5 * (lo[0] + hi[0]) - c[0]).hypot(0.5 * (lo[1] + hi[1]) - c[1]);
                if eye.z < h {
                    assert!(boxed > 0.005, "the box's centre is {boxed} m off");
                }
                // The completion's circles lie on the true side all round.
                for p in fit.completion(seen, 0.005).iter().filter(|p| p.z < h - 0.01) {
                    assert!(((p.x - c[0]).hypot(p.y - c[1]) - r).abs() < 0.003, "{p}");
                }
            }
        }
    }

    /// The planner's model of a cylinder whose near side clutter half
    /// hides (seen from below its top, so the lid does not give its box
    /// away): completed about the fitted axis, its far side is where the
    /// true one is; mirrored through the seen box's centre, a slice of the
    /// far side is left out. Seen whole, it is mirrored by default.
    #[test]
    fn a_half_hidden_cylinders_model_reaches_its_far_side() {
        use crate::planner::{Scene, SceneModel, SceneOptions, Table};
        let (c, r, h) = ([0.7, 0.05], 0.0376, 0.093);
        let eye = Point3::new(0.1, 0.3, 0.08);
        let view = [c[0] - eye.x, c[1] - eye.y];
        let cloud: Vec<Point3<f64>> = seen_cylinder(eye, c, r, h, 0.003, 0.001)
            .into_iter()
            .filter(|p| view[0] * (p.y - c[1]) - view[1] * (p.x - c[0]) > -0.01)
            .collect();
        let build = |cloud: &[Point3<f64>], opts: &SceneOptions| {
            let table = Table { min: [0.5, -0.2], max: [0.9, 0.2], z: 0.0 };
            let scene = Scene { object_camera: Some(eye), ..Scene::new(cloud.to_vec(), vec![], table) };
            SceneModel::build(&scene, opts).unwrap()
        };
        let model = |cloud: &[Point3<f64>], round_object: bool| {
            build(cloud, &SceneOptions { round_object, ..SceneOptions::default() })
        };
        // How far outside each model the true far side is, at its worst
        // (the model's SDF on the true surface, half way up, within 40° of
        // the point farthest from the camera).
        let far_side_out = |m: &SceneModel| {
            let sdf = m.object_sdf.as_ref().unwrap();
            (-40..=40)
                .map(|i| {
                    let t = view[1].atan2(view[0]) + f64::from(i).to_radians();
                    let p = Point3::new(c[0] + r * t.cos(), c[1] + r * t.sin(), 0.5 * h);
                    sdf.field().sample(&p).distance
                })
                .fold(f64::NEG_INFINITY, f64::max)
        };
        let (fitted, mirrored) = (model(&cloud, true), model(&cloud, false));
        // Seen whole (its near half), the cylinder is mirrored through its
        // box's centre unless every seen side is to be completed.
        let whole = seen_cylinder(eye, c, r, h, 0.003, 0.001);
        assert_eq!(model(&whole, true).object.round, None);
        let every = SceneOptions { round_max_span: std::f64::consts::TAU, ..SceneOptions::default() };
        assert!(build(&whole, &every).object.round.is_some());
        assert!(fitted.object.round.is_some());
        assert_eq!(mirrored.object.round, None);
        let (f, m) = (far_side_out(&fitted), far_side_out(&mirrored));
        assert!(f < 0.004, "the fitted model leaves the far side out by {f} m");
        assert!(m > 0.008, "the mirrored model leaves the far side out by {m} m");
    }

    /// A box seen at a corner, a box seen face-on and an L seen from its
    /// side are not round.
    #[test]
    fn flat_faces_are_not_round() {
        let eye = Point3::new(0.2, -0.1, 0.5);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let mut faces = |corner: [f64; 2], legs: [[f64; 2]; 2], h: f64| {
            let mut out = Vec::new();
            for leg in legs {
                for i in 0..=20 {
                    let mut z = 0.0;
                    while z <= h {
                        let t = i as f64 / 20.0;
                        let p = Point3::new(corner[0] + t * leg[0], corner[1] + t * leg[1], z);
                        let ray = (p - eye).normalize();
                        out.push(p + ray * rng.random_range(-0.001..=0.001));
                        z += 0.004;
                    }
                }
            }
            out
        };
        let cube_corner = faces([0.68, 0.03], [[0.057, 0.0], [0.0, 0.057]], 0.057);
        let box_corner = faces([0.68, 0.03], [[0.05, 0.0], [0.0, 0.073]], 0.2);
        let face_on = faces([0.68, 0.0], [[0.0, 0.08], [0.0, 0.0]], 0.2);
        for (name, cloud) in [("cube corner", cube_corner), ("box corner", box_corner), ("face", face_on)] {
            assert_eq!(RoundFit::fit(&cloud, 0.01, 0.0015), None, "{name}");
        }
    }

    /// Too few points, a zero band or tolerance, and an empty cloud give no
    /// fit rather than a panic.
    #[test]
    fn degenerate_input_gives_no_fit() {
        assert_eq!(RoundFit::fit(&[], 0.01, 0.0015), None);
        let few = seen_cylinder(Point3::new(0.2, -0.1, 0.5), [0.7, 0.0], 0.03, 0.012, 0.01, 0.0);
        assert_eq!(RoundFit::fit(&few, 0.01, 0.0015), None);
        let cloud = seen_cylinder(Point3::new(0.2, -0.1, 0.5), [0.7, 0.0], 0.03, 0.1, 0.003, 0.0);
        assert_eq!(RoundFit::fit(&cloud, 0.0, 0.0015), None);
        assert_eq!(RoundFit::fit(&cloud, 0.01, 0.0), None);
        assert!(RoundFit::fit(&cloud, 0.01, 0.0015).is_some());
    }
}
