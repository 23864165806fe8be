//! numpy in, numpy out: checked conversions between array-likes and
//! nalgebra types. Errors name the argument and say what shape it has.
//! Arrays are copied in, so that nothing reads a numpy buffer without the GIL.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion};
use numpy::ndarray::{Array2, ArrayViewD};
use numpy::{AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArrayLikeDyn};
use pyo3::prelude::*;

use crate::errors::invalid;

/// An array-like as a float64 array of any shape (lists and other dtypes
/// are converted; contiguous float64 arrays are viewed, with the GIL held).
fn as_f64<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<PyArrayLikeDyn<'py, f64, AllowTypeChange>> {
    obj.extract().map_err(|_| invalid(format!("{what} must be an array of numbers")))
}

fn shape_of(a: &ArrayViewD<'_, f64>) -> String {
    match a.shape() {
        [n] => format!("({n},)"),
        dims => format!("({})", dims.iter().map(ToString::to_string).collect::<Vec<_>>().join(", ")),
    }
}

fn non_finite(what: &str, i: usize, p: &[f64; 3]) -> PyErr {
    invalid(format!("{what}: point {i} is not finite ({}, {}, {})", p[0], p[1], p[2]))
}

/// Calls `f` with the rows of an (N, 3) array of points, copied out of the
/// array. Always copied: the callers release the GIL while they read the
/// points, and another Python thread could write the array meanwhile (a
/// data race, were they read in place); the copy costs a few per cent of
/// the work done with it. With `finite`, a NaN or infinite point is an
/// error naming its row.
pub fn with_points<R>(
    obj: &Bound<'_, PyAny>,
    what: &str,
    finite: bool,
    f: impl FnOnce(&[[f64; 3]]) -> R,
) -> PyResult<R> {
    let arr = as_f64(obj, what)?;
    let a = arr.as_array();
    if a.ndim() != 2 || a.shape()[1] != 3 {
        return Err(invalid(format!("{what} must have shape (N, 3), got {}", shape_of(&a))));
    }
    // ndarray's `as_slice` is for C (row-major) order only; numpy's would
    // also hand out a Fortran-ordered buffer, whose triples are not points.
    let rows: Vec<[f64; 3]> = match a.as_slice() {
        Some(flat) => flat.as_chunks::<3>().0.to_vec(),
        None => a.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect(),
    };
    if finite && let Some(i) = rows.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(non_finite(what, i, &rows[i]));
    }
    Ok(f(&rows))
}

/// An (N, 3) array of points, copied; with `finite`, a NaN or infinite
/// point is an error naming its row.
pub fn points(obj: &Bound<'_, PyAny>, what: &str, finite: bool) -> PyResult<Vec<Point3<f64>>> {
    with_points(obj, what, finite, |rows| rows.iter().map(|&p| Point3::from(p)).collect())
}

/// A vector of length `n` (any length when `None`), all finite.
pub fn vector(obj: &Bound<'_, PyAny>, n: Option<usize>, what: &str) -> PyResult<Vec<f64>> {
    let arr = as_f64(obj, what)?;
    let a = arr.as_array();
    let ok_len = n.is_none_or(|n| a.len() == n);
    if a.ndim() != 1 || !ok_len {
        let want = n.map_or("a vector".to_string(), |n| format!("shape ({n},)"));
        return Err(invalid(format!("{what} must have {want}, got {}", shape_of(&a))));
    }
    let v: Vec<f64> = a.iter().copied().collect();
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(invalid(format!("{what}[{i}] is not finite")));
    }
    Ok(v)
}

/// `n` instance labels (whole numbers from 0 to 2³² − 1), one per point
/// of a cloud of `n`.
pub fn labels(obj: &Bound<'_, PyAny>, n: usize, what: &str) -> PyResult<Vec<u32>> {
    let v = vector(obj, None, what)?;
    if v.len() != n {
        return Err(invalid(format!("{what} has {} labels for {n} points (one per point)", v.len())));
    }
    v.iter()
        .enumerate()
        .map(|(i, &x)| {
            if x.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&x) {
                Ok(x as u32)
            } else {
                Err(invalid(format!("{what}[{i}] = {x} is not a label (a whole number from 0 to 2^32 - 1)")))
            }
        })
        .collect()
}

/// A fixed-size vector.
pub fn fixed<const N: usize>(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<[f64; N]> {
    let v = vector(obj, Some(N), what)?;
    Ok(std::array::from_fn(|i| v[i]))
}

/// A rigid transform given as a 4×4 homogeneous matrix: the rotation part
/// must be orthonormal with determinant +1 (to 1e-6) and the last row
/// `[0, 0, 0, 1]`.
pub fn isometry(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Isometry3<f64>> {
    let arr = as_f64(obj, what)?;
    let a = arr.as_array();
    if a.shape() != [4, 4] {
        return Err(invalid(format!("{what} must be a 4x4 matrix, got shape {}", shape_of(&a))));
    }
    if a.iter().any(|v| !v.is_finite()) {
        return Err(invalid(format!("{what} has a non-finite entry")));
    }
    let r = Matrix3::from_fn(|i, j| a[[i, j]]);
    let last = [a[[3, 0]], a[[3, 1]], a[[3, 2]], a[[3, 3]]];
    let err = (r.transpose() * r - Matrix3::identity()).abs().max();
    if err > 1e-6 || r.determinant() < 0.0 || last != [0.0, 0.0, 0.0, 1.0] {
        return Err(invalid(format!(
            "{what} is not a rigid transform (rotation orthonormality error {err:.2e}, det {:.6}, last row {last:?})",
            r.determinant()
        )));
    }
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Ok(Isometry3::from_parts(Translation3::new(a[[0, 3]], a[[1, 3]], a[[2, 3]]), rotation))
}

/// The 4×4 homogeneous matrix of `x`.
pub fn matrix<'py>(py: Python<'py>, x: &Isometry3<f64>) -> Bound<'py, PyArray2<f64>> {
    let h = x.to_homogeneous();
    Array2::from_shape_fn((4, 4), |(i, j)| h[(i, j)]).into_pyarray(py)
}

/// An (N, 3) array of points.
pub fn points_array<'py>(py: Python<'py>, pts: &[Point3<f64>]) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((pts.len(), 3), |(i, j)| pts[i][j]).into_pyarray(py)
}

/// A 1-D array.
pub fn array1<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

/// Rows of equal length as an (N, cols) array (`cols` when there are none).
pub fn rows_array<'py>(py: Python<'py>, rows: &[Vec<f64>], cols: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let cols = rows.first().map_or(cols, Vec::len);
    if let Some(i) = rows.iter().position(|r| r.len() != cols) {
        return Err(invalid(format!("row {i} has {} values, row 0 has {cols}", rows[i].len())));
    }
    Ok(Array2::from_shape_fn((rows.len(), cols), |(i, j)| rows[i][j]).into_pyarray(py))
}

/// The shape of an array-like (after conversion to float64).
pub fn shape(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<usize>> {
    Ok(as_f64(obj, what)?.as_array().shape().to_vec())
}

/// A (2, 3) array-like of grid bounds: (min_xyz, max_xyz).
pub fn bounds(obj: &Bound<'_, PyAny>) -> PyResult<[[f64; 3]; 2]> {
    let arr = as_f64(obj, "bounds")?;
    let a = arr.as_array();
    if a.shape() != [2, 3] {
        return Err(invalid(format!("bounds must be (min_xyz, max_xyz), shape (2, 3), got {}", shape_of(&a))));
    }
    Ok([0, 1].map(|i| [0, 1, 2].map(|j| a[[i, j]])))
}
