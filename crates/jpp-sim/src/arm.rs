//! The arm along a motion: inverse kinematics of the palm path and
//! collision of the arm's links with the scene. The arm is not simulated
//! dynamically (the issue asks for a check); its links are posed by
//! forward kinematics of the bundled URDF and tested with parry.

use jpp_core::robot::{Chain, Geometry, IkOptions, IkStatus, IkTarget, RobotModel, solve_ik};
use nalgebra::Isometry3;
use rapier3d::parry::shape::SharedShape;

use crate::hand::bundled_urdf;
use crate::object::PosedShape;
use crate::solid::{Solid, touching};
use crate::{Error, Result};

/// A [`Solid`] and its pose (in whatever frame the context says).
pub type PosedSolid = (Solid, Isometry3<f64>);

/// The arm from its base link to the palm, with each link's shapes.
#[derive(Clone, Debug)]
pub struct ArmModel {
    chain: Chain,
    /// For each chain frame: the link's collision shapes in the link frame.
    links: Vec<(String, Vec<PosedSolid>)>,
    /// A comfortable configuration used to seed IK when nothing better is known.
    pub home: Vec<f64>,
}

/// A URDF collision geometry as a parry shape, with the pose that puts
/// it in the URDF's frame (cylinders: parry's about y, URDF's about z).
fn shape_of(g: &Geometry) -> Result<PosedShape> {
    let to_z = Isometry3::rotation(nalgebra::Vector3::x() * std::f64::consts::FRAC_PI_2);
    Ok(match g {
        Geometry::Box { half_extents: h } => {
            (SharedShape::cuboid(h.x as f32, h.y as f32, h.z as f32), Isometry3::identity())
        }
        Geometry::Cylinder { radius, length } => (SharedShape::cylinder(*length as f32 / 2.0, *radius as f32), to_z),
        Geometry::Capsule { radius, length } => {
            (SharedShape::capsule_z(*length as f32 / 2.0, *radius as f32), Isometry3::identity())
        }
        Geometry::Sphere { radius } => (SharedShape::ball(*radius as f32), Isometry3::identity()),
        Geometry::Mesh { path, .. } => {
            return Err(Error::Invalid(format!(
                "link mesh {} is not supported by jpp-sim's kinematic checks",
                path.display()
            )));
        }
    })
}

/// [`shape_of`] as a [`Solid`], for the kinematic checks.
pub(crate) fn solid_of(g: &Geometry) -> Result<PosedSolid> {
    let (s, x) = shape_of(g)?;
    Ok((Solid::of(s.as_ref())?, x))
}

impl ArmModel {
    /// The bundled iiwa, from `iiwa_link_0` to `reflex_palm`. The base
    /// link (fixed to its mount) and the palm (simulated as part of the
    /// hand) are not checked.
    pub fn bundled() -> Result<Self> {
        let model = RobotModel::from_urdf_file(&bundled_urdf(), &[])?;
        Self::new(&model, "iiwa_link_0", "reflex_palm")
    }

    /// The arm of `model` between `base` and `palm`.
    pub fn new(model: &RobotModel, base: &str, palm: &str) -> Result<Self> {
        let chain = Chain::new(model, base, palm)?;
        let palm_link = model.link(palm)?;
        let links = (0..chain.len())
            .map(|k| {
                let l = chain.link_of_frame(k);
                let shapes = if l == palm_link {
                    vec![]
                } else {
                    model.links[l]
                        .collision
                        .iter()
                        .map(|(x, g)| solid_of(g).map(|(s, y)| (s, x * y)))
                        .collect::<Result<_>>()?
                };
                Ok((model.links[l].name.clone(), shapes))
            })
            .collect::<Result<_>>()?;
        let n = chain.dof();
        let mut home = vec![0.0; n];
        if n == 7 {
            home = vec![0.0, 0.6, 0.0, -1.4, 0.0, 1.1, 0.0];
        }
        Ok(Self { chain, links, home })
    }

    /// Degrees of freedom.
    pub fn dof(&self) -> usize {
        self.chain.dof()
    }

    /// Joint limits: lower, upper (radians).
    pub fn limits(&self) -> (&[f64], &[f64]) {
        (self.chain.lower(), self.chain.upper())
    }

    /// Palm pose in the arm's base frame.
    pub fn palm_pose(&self, q: &[f64]) -> Result<Isometry3<f64>> {
        Ok(self.chain.tip_pose(q)?)
    }

    /// Checks a joint vector's size, finiteness and limits.
    pub fn check_q(&self, q: &[f64], what: &str) -> Result<()> {
        if q.len() != self.dof() {
            return Err(Error::Invalid(format!("{what}: {} joint values, the arm has {}", q.len(), self.dof())));
        }
        for (i, v) in q.iter().enumerate() {
            let (lo, hi) = (self.chain.lower()[i], self.chain.upper()[i]);
            if !v.is_finite() || *v < lo - 1e-6 || *v > hi + 1e-6 {
                return Err(Error::Invalid(format!("{what}: joint {i} = {v} outside [{lo:.3}, {hi:.3}]")));
            }
        }
        Ok(())
    }

    /// IK for a palm pose in the base frame, from `seed`; `None` if it does
    /// not converge to 1 mm and 0.01 rad.
    pub fn ik(&self, palm: &Isometry3<f64>, seed: &[f64]) -> Option<Vec<f64>> {
        let opts =
            IkOptions { restarts: 8, position_tolerance: 1e-3, orientation_tolerance: 1e-2, ..IkOptions::default() };
        let r = solve_ik(&self.chain, &IkTarget::pose(palm), seed, &opts).ok()?;
        (r.status == IkStatus::Converged).then_some(r.q)
    }

    /// The links (by name) of configuration `q` that touch any of
    /// `obstacles` (world poses; `base` is the arm base in the world),
    /// with the obstacle's index.
    pub fn collisions(
        &self,
        base: &Isometry3<f64>,
        q: &[f64],
        obstacles: &[PosedSolid],
    ) -> Result<Vec<(String, usize)>> {
        let mut frames = vec![Isometry3::identity(); self.chain.len()];
        self.chain.fk(q, &mut frames)?;
        let mut hits = Vec::new();
        for (k, (name, shapes)) in self.links.iter().enumerate() {
            for (s, x) in shapes {
                let xw = base * frames[k] * x;
                for (j, (o, xo)) in obstacles.iter().enumerate() {
                    if touching(s, &xw, o, xo) {
                        hits.push((name.clone(), j));
                    }
                }
            }
        }
        hits.sort();
        hits.dedup();
        Ok(hits)
    }
}
