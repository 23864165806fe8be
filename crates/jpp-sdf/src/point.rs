//! Point types accepted as input.

use nalgebra::{Point3, Vector3};

/// A 3D point in world coordinates (metres), in any of the layouts point
/// clouds come in: `[f32; 3]`, `[f64; 3]`, nalgebra points and vectors.
pub trait ToPoint3: Copy + Send + Sync {
    /// The point in `f64`.
    fn to_point3(self) -> Point3<f64>;
}

impl ToPoint3 for [f64; 3] {
    #[inline]
    fn to_point3(self) -> Point3<f64> {
        Point3::new(self[0], self[1], self[2])
    }
}

impl ToPoint3 for [f32; 3] {
    #[inline]
    fn to_point3(self) -> Point3<f64> {
        Point3::new(self[0].into(), self[1].into(), self[2].into())
    }
}

impl ToPoint3 for Point3<f64> {
    #[inline]
    fn to_point3(self) -> Point3<f64> {
        self
    }
}

impl ToPoint3 for Point3<f32> {
    #[inline]
    fn to_point3(self) -> Point3<f64> {
        self.cast()
    }
}

impl ToPoint3 for Vector3<f64> {
    #[inline]
    fn to_point3(self) -> Point3<f64> {
        Point3::from(self)
    }
}

impl ToPoint3 for Vector3<f32> {
    #[inline]
    fn to_point3(self) -> Point3<f64> {
        Point3::from(self.cast())
    }
}
