//! A robot's kinematic tree, read from URDF.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::{Error, Result};

/// The kind of a joint. Floating, planar and spherical joints are rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis within limits (radians).
    Revolute,
    /// Rotation about the axis without limits.
    Continuous,
    /// Translation along the axis within limits (metres).
    Prismatic,
    /// No motion.
    Fixed,
}

/// A joint that copies another: `q = multiplier · q_joint + offset`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mimic {
    /// Index of the joint it follows.
    pub joint: usize,
    /// Multiplier.
    pub multiplier: f64,
    /// Offset (radians or metres).
    pub offset: f64,
}

/// A joint of the tree.
#[derive(Clone, Debug)]
pub struct Joint {
    /// Name in the URDF.
    pub name: String,
    /// Kind.
    pub kind: JointKind,
    /// Index of the parent link.
    pub parent: usize,
    /// Index of the child link.
    pub child: usize,
    /// `X_PJ`: the joint frame in the parent link frame at zero motion.
    pub origin: Isometry3<f64>,
    /// Motion axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Lower limit (−∞ for continuous joints).
    pub lower: f64,
    /// Upper limit (+∞ for continuous joints).
    pub upper: f64,
    /// Set when the joint follows another.
    pub mimic: Option<Mimic>,
}

/// Collision geometry of a link, in the link frame.
#[derive(Clone, Debug, PartialEq)]
pub enum Geometry {
    /// A box with these half extents (metres).
    Box {
        /// Half extents.
        half_extents: Vector3<f64>,
    },
    /// A cylinder along z, centred on the origin.
    Cylinder {
        /// Radius (metres).
        radius: f64,
        /// Length (metres).
        length: f64,
    },
    /// A capsule along z, centred on the origin.
    Capsule {
        /// Radius (metres).
        radius: f64,
        /// Length of the cylindrical part (metres).
        length: f64,
    },
    /// A sphere centred on the origin.
    Sphere {
        /// Radius (metres).
        radius: f64,
    },
    /// A mesh file, resolved to a path that exists.
    Mesh {
        /// The resolved file.
        path: PathBuf,
        /// Scale per axis.
        scale: Vector3<f64>,
    },
}

/// A link of the tree.
#[derive(Clone, Debug)]
pub struct Link {
    /// Name in the URDF.
    pub name: String,
    /// Index of the joint whose child this link is (`None` for the root).
    pub parent_joint: Option<usize>,
    /// Collision shapes: pose in the link frame and geometry.
    pub collision: Vec<(Isometry3<f64>, Geometry)>,
}

/// A robot: links and joints forming a tree.
#[derive(Clone, Debug)]
pub struct RobotModel {
    /// Robot name.
    pub name: String,
    /// Links; `links[root]` has no parent joint.
    pub links: Vec<Link>,
    /// Joints.
    pub joints: Vec<Joint>,
    /// Index of the root link.
    pub root: usize,
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = *p.xyz;
    let [r, pi, ya] = *p.rpy;
    // URDF: translate, then rotate by R = Rz(yaw) Ry(pitch) Rx(roll).
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_euler_angles(r, pi, ya))
}

impl RobotModel {
    /// The bundled iiwa 7 with its three-finger hand
    /// (`assets/robots/iiwa7_reflex/`), built in: its URDF has primitives
    /// only, no mesh files to find.
    pub fn bundled() -> Result<Self> {
        let urdf = include_str!("../../../../assets/robots/iiwa7_reflex/iiwa7_reflex.urdf");
        Self::parse(urdf, "<bundled iiwa7_reflex.urdf>", None, &[])
    }

    /// Reads a URDF file. Mesh paths are resolved relative to the file, and
    /// `package://NAME/...` URIs by looking for `NAME/...` under each of
    /// `package_dirs` (ROS's `ROS_PACKAGE_PATH` roots) in turn.
    pub fn from_urdf_file(path: &Path, package_dirs: &[PathBuf]) -> Result<Self> {
        let source = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| Error::urdf(&source, "file", e))?;
        Self::parse(&text, &source, path.parent(), package_dirs)
    }

    /// Reads a URDF from a string; relative mesh paths resolve against `base_dir`.
    pub fn from_urdf_str(text: &str, base_dir: Option<&Path>, package_dirs: &[PathBuf]) -> Result<Self> {
        Self::parse(text, "<string>", base_dir, package_dirs)
    }

    fn parse(text: &str, source: &str, base_dir: Option<&Path>, package_dirs: &[PathBuf]) -> Result<Self> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| Error::urdf(source, "robot", e))?;
        let mut links = Vec::with_capacity(robot.links.len());
        for l in &robot.links {
            let mut collision = Vec::new();
            for c in &l.collision {
                let g = match &c.geometry {
                    urdf_rs::Geometry::Box { size } => {
                        Geometry::Box { half_extents: Vector3::new(size[0], size[1], size[2]) * 0.5 }
                    }
                    urdf_rs::Geometry::Cylinder { radius, length } => {
                        Geometry::Cylinder { radius: *radius, length: *length }
                    }
                    urdf_rs::Geometry::Capsule { radius, length } => {
                        Geometry::Capsule { radius: *radius, length: *length }
                    }
                    urdf_rs::Geometry::Sphere { radius } => Geometry::Sphere { radius: *radius },
                    urdf_rs::Geometry::Mesh { filename, scale } => {
                        let path = resolve_mesh(filename, base_dir, package_dirs).ok_or_else(|| {
                            Error::urdf(
                                source,
                                &format!("link '{}' mesh '{filename}'", l.name),
                                "file not found (relative to the URDF, or under the package directories)",
                            )
                        })?;
                        let s = scale.map_or([1.0; 3], |s| *s);
                        Geometry::Mesh { path, scale: Vector3::new(s[0], s[1], s[2]) }
                    }
                };
                collision.push((pose(&c.origin), g));
            }
            links.push(Link { name: l.name.clone(), parent_joint: None, collision });
        }
        let link_index = |name: &str, joint: &str| {
            links
                .iter()
                .position(|l| l.name == name)
                .ok_or_else(|| Error::urdf(source, &format!("joint '{joint}'"), format!("no link named '{name}'")))
        };
        let mut joints = Vec::with_capacity(robot.joints.len());
        for j in &robot.joints {
            let parent = link_index(&j.parent.link, &j.name)?;
            let child = link_index(&j.child.link, &j.name)?;
            let kind = match j.joint_type {
                urdf_rs::JointType::Revolute => JointKind::Revolute,
                urdf_rs::JointType::Continuous => JointKind::Continuous,
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                ref other => {
                    return Err(Error::urdf(
                        source,
                        &format!("joint '{}'", j.name),
                        format!("{other:?} joints are not supported"),
                    ));
                }
            };
            let a = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]);
            let axis = Unit::try_new(a, 1e-12)
                .ok_or_else(|| Error::urdf(source, &format!("joint '{}'", j.name), "zero axis"))?;
            // urdf-rs reads a missing <limit> as all zeros (a present one
            // needs its velocity): refused, as urdfdom refuses it, rather
            // than a joint frozen at 0.
            let no_limit = j.limit == urdf_rs::JointLimit::default();
            if no_limit && matches!(kind, JointKind::Revolute | JointKind::Prismatic) {
                return Err(Error::urdf(
                    source,
                    &format!("joint '{}'", j.name),
                    "is revolute or prismatic but has no <limit> (a joint without limits is continuous)",
                ));
            }
            let (lower, upper) = match kind {
                JointKind::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
                JointKind::Fixed => (0.0, 0.0),
                _ => (j.limit.lower, j.limit.upper),
            };
            if lower.is_nan() || upper.is_nan() || lower > upper {
                return Err(Error::urdf(source, &format!("joint '{}'", j.name), format!("limits {lower} > {upper}")));
            }
            joints.push(Joint {
                name: j.name.clone(),
                kind,
                parent,
                child,
                origin: pose(&j.origin),
                axis,
                lower,
                upper,
                mimic: None,
            });
        }
        // Mimics, once every joint has an index.
        for (k, j) in robot.joints.iter().enumerate() {
            if let Some(m) = &j.mimic {
                let joint = joints.iter().position(|o| o.name == m.joint).ok_or_else(|| {
                    Error::urdf(source, &format!("joint '{}'", j.name), format!("mimics unknown joint '{}'", m.joint))
                })?;
                joints[k].mimic =
                    Some(Mimic { joint, multiplier: m.multiplier.unwrap_or(1.0), offset: m.offset.unwrap_or(0.0) });
            }
        }
        // A mimic of a mimic follows the joint at the end of the line
        // (q = a·(b·q₀ + c) + d): every mimic names a joint that moves by
        // itself, as a chain's variables need.
        for k in 0..joints.len() {
            let Some(mut m) = joints[k].mimic else { continue };
            let mut hops = 0;
            while let Some(next) = joints[m.joint].mimic {
                hops += 1;
                if m.joint == k || hops > joints.len() {
                    return Err(Error::urdf(source, &format!("joint '{}'", joints[k].name), "its mimics form a cycle"));
                }
                m = Mimic {
                    joint: next.joint,
                    multiplier: m.multiplier * next.multiplier,
                    offset: m.multiplier * next.offset + m.offset,
                };
            }
            if joints[m.joint].kind == JointKind::Fixed {
                let msg = format!("mimics fixed joint '{}', which never moves", joints[m.joint].name);
                return Err(Error::urdf(source, &format!("joint '{}'", joints[k].name), msg));
            }
            joints[k].mimic = Some(m);
        }
        for (k, j) in joints.iter().enumerate() {
            if links[j.child].parent_joint.replace(k).is_some() {
                return Err(Error::urdf(source, &format!("link '{}'", links[j.child].name), "has two parent joints"));
            }
        }
        let roots: Vec<usize> = (0..links.len()).filter(|&i| links[i].parent_joint.is_none()).collect();
        let [root] = roots[..] else {
            return Err(Error::urdf(source, "robot", format!("expected one root link, found {}", roots.len())));
        };
        // Every link reaches the root (with one root and one parent each,
        // a link that does not sits on a cycle of joints).
        for start in 0..links.len() {
            let mut link = start;
            for _ in 0..=links.len() {
                match links[link].parent_joint {
                    Some(j) => link = joints[j].parent,
                    None => break,
                }
            }
            if link != root {
                return Err(Error::urdf(
                    source,
                    &format!("link '{}'", links[start].name),
                    "its joints form a cycle that never reaches the root link",
                ));
            }
        }
        Ok(Self { name: robot.name, links, joints, root })
    }

    /// Index of a link by name.
    pub fn link(&self, name: &str) -> Result<usize> {
        self.links
            .iter()
            .position(|l| l.name == name)
            .ok_or_else(|| Error::UnknownName { kind: "link", name: name.to_string() })
    }

    /// Index of a joint by name.
    pub fn joint(&self, name: &str) -> Result<usize> {
        self.joints
            .iter()
            .position(|j| j.name == name)
            .ok_or_else(|| Error::UnknownName { kind: "joint", name: name.to_string() })
    }

    /// Joints from `base` down to `tip` (in order), if `base` is an ancestor of `tip`.
    pub fn path(&self, base: usize, tip: usize) -> Result<Vec<usize>> {
        let mut path = Vec::new();
        let mut link = tip;
        while link != base {
            let Some(j) = self.links[link].parent_joint else {
                return Err(Error::NotAChain {
                    base: self.links[base].name.clone(),
                    tip: self.links[tip].name.clone(),
                });
            };
            path.push(j);
            link = self.joints[j].parent;
        }
        path.reverse();
        Ok(path)
    }
}

/// `package://NAME/REST` → `DIR/NAME/REST` for the first DIR holding it;
/// `file://PATH` and plain paths → relative to `base_dir` unless absolute.
fn resolve_mesh(filename: &str, base_dir: Option<&Path>, package_dirs: &[PathBuf]) -> Option<PathBuf> {
    if let Some(rest) = filename.strip_prefix("package://") {
        return package_dirs.iter().map(|d| d.join(rest)).find(|p| p.is_file());
    }
    let plain = filename.strip_prefix("file://").unwrap_or(filename);
    let p = Path::new(plain);
    let p = if p.is_absolute() { p.to_path_buf() } else { base_dir.map_or_else(|| p.to_path_buf(), |d| d.join(p)) };
    p.is_file().then_some(p)
}
