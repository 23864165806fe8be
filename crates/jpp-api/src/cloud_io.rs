//! Point-cloud files: PLY (ascii, binary little- or big-endian; float or
//! double `x y z` in a `vertex` element) and NPY (`N × 3`, float32 or
//! float64, C or Fortran order). Parsing is done by `ply-rs-bw` and `npyz`.

use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use nalgebra::Point3;
use npyz::WriterBuilder;
use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{
    Addable, DefaultElement, ElementDef, Encoding, Ply, Property, PropertyAccess, PropertyAccessResult, PropertyDef,
    PropertyType, ScalarType,
};

/// Reads a cloud, choosing the format by extension (`.ply` or `.npy`).
/// Points are returned as they are in the file, NaNs included.
pub fn read_cloud(path: &Path) -> Result<Vec<Point3<f64>>> {
    match extension(path).as_deref() {
        Some("ply") => read_ply(path),
        Some("npy") => read_npy(path),
        _ => bail!("{}: unsupported cloud format; use .ply or .npy", path.display()),
    }
}

fn extension(path: &Path) -> Option<String> {
    path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase)
}

/// One vertex (the header check in `read_ply` rejects files that lack x, y or z).
#[derive(Default)]
struct Xyz {
    p: [f64; 3],
}

impl PropertyAccess for Xyz {
    fn new() -> Self {
        Self::default()
    }

    fn set_property(&mut self, key: &str, property: Property) -> PropertyAccessResult {
        let axis = match key {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => return PropertyAccessResult::Ignored,
        };
        self.p[axis] = match property {
            Property::Float(v) => v.into(),
            Property::Double(v) => v,
            _ => return PropertyAccessResult::UnsupportedType,
        };
        PropertyAccessResult::Set
    }
}

fn read_ply(path: &Path) -> Result<Vec<Point3<f64>>> {
    let file = File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    let mut reader = Reader::new(BufReader::new(file));
    let vertex_parser = Parser::<Xyz>::new();
    let header =
        vertex_parser.read_header(&mut reader).map_err(|e| anyhow!("{}: malformed PLY header: {e}", path.display()))?;
    let skip_parser = Parser::<DefaultElement>::new();
    for (_, element) in &header.elements {
        if element.name != "vertex" {
            // Elements are stored in header order: read past any before the vertices.
            skip_parser
                .read_payload_for_element(&mut reader, element, &header)
                .map_err(|e| anyhow!("{}: malformed PLY element '{}': {e}", path.display(), element.name))?;
            continue;
        }
        for axis in ["x", "y", "z"] {
            match element.properties.get(axis).map(|p| &p.data_type) {
                Some(PropertyType::Scalar(ScalarType::Float | ScalarType::Double)) => {}
                Some(other) => {
                    bail!("{}: PLY vertex property '{axis}' is {other:?}; expected float or double", path.display())
                }
                None => bail!("{}: PLY vertex element has no property '{axis}'", path.display()),
            }
        }
        let vertices = vertex_parser
            .read_payload_for_element(&mut reader, element, &header)
            .map_err(|e| anyhow!("{}: malformed PLY vertex data: {e}", path.display()))?;
        // The vertices last: nothing may follow them (but an ascii file's
        // trailing whitespace). More data means the count is wrong, or a
        // binary file was copied as text (CRLF), and its points are garbage.
        if header.elements.values().last().is_some_and(|last| last.name == "vertex") {
            use std::io::Read;
            let mut rest = Vec::new();
            reader
                .get_mut()
                .take(1 << 20)
                .read_to_end(&mut rest)
                .with_context(|| format!("reading {}", path.display()))?;
            let ascii = matches!(header.encoding, Encoding::Ascii);
            if !(rest.is_empty() || ascii && rest.iter().all(u8::is_ascii_whitespace)) {
                bail!(
                    "{}: data follows the {} vertices the PLY header states; the count is wrong, or a binary file \
                     was changed (copied as text?)",
                    path.display(),
                    vertices.len()
                );
            }
        }
        return Ok(vertices.into_iter().map(|v| Point3::from(v.p)).collect());
    }
    bail!("{}: PLY file has no 'vertex' element", path.display())
}

/// The shape an NPY file's header states, read before npyz sees it: npyz
/// multiplies the dimensions out unchecked (an overflow panic in a debug
/// build, a wrapped count in a release one). `Ok(None)` where the header
/// names no shape (npyz then refuses the file); a shape it names but that
/// cannot be read here is an error, not a file let through unchecked.
/// As npyz, it takes a tuple or a list, in either quotes.
fn npy_header_shape(path: &Path) -> Result<Option<Vec<u128>>> {
    use std::io::Read;
    let mut head = vec![];
    File::open(path)
        .and_then(|f| f.take(1 << 16).read_to_end(&mut head))
        .with_context(|| format!("cannot read {}", path.display()))?;
    let text = String::from_utf8_lossy(&head);
    let Some(at) = ["'shape'", "\"shape\""].iter().filter_map(|k| text.find(k).map(|i| i + k.len())).min() else {
        return Ok(None);
    };
    let unreadable = || anyhow!("{}: cannot read the NPY header's shape", path.display());
    let after = text[at..].trim_start().strip_prefix(':').ok_or_else(unreadable)?.trim_start();
    let close = match after.chars().next() {
        Some('(') => ')',
        Some('[') => ']',
        _ => return Err(unreadable()),
    };
    let inside = &after[1..after.find(close).ok_or_else(unreadable)?];
    let dims: Option<Vec<u128>> =
        inside.split(',').map(str::trim).filter(|s| !s.is_empty()).map(|s| s.parse().ok()).collect();
    dims.map(Some).ok_or_else(unreadable)
}

fn read_npy(path: &Path) -> Result<Vec<Point3<f64>>> {
    let bytes = std::fs::metadata(path).with_context(|| format!("cannot read {}", path.display()))?.len();
    // At least a byte a value whatever the dtype (checked below, once
    // known): more than the file holds is a lie.
    if let Some(shape) = npy_header_shape(path)?
        && shape.iter().try_fold(1u128, |a, d| a.checked_mul(*d)).is_none_or(|b| b > u128::from(bytes))
    {
        bail!("{}: the NPY header promises shape {shape:?}, more than the file's {bytes} bytes hold", path.display());
    }
    let file = File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    let npy =
        npyz::NpyFile::new(BufReader::new(file)).map_err(|e| anyhow!("{}: malformed NPY file: {e}", path.display()))?;
    let shape = npy.shape().to_vec();
    if shape.len() != 2 || shape[1] != 3 {
        bail!("{}: NPY array has shape {shape:?}; expected (N, 3)", path.display());
    }
    let n = usize::try_from(shape[0]).unwrap_or(usize::MAX);
    let order = npy.order();
    let size = match npy.dtype() {
        npyz::DType::Plain(t) if t.type_char() == npyz::TypeChar::Float && [4, 8].contains(&t.size_field()) => {
            t.size_field() as usize
        }
        other => bail!("{}: NPY dtype {} is not float32 or float64", path.display(), other.descr()),
    };
    // The header's count against the file, before anything is allocated for it.
    if n.checked_mul(3 * size).is_none_or(|b| b as u64 > bytes) {
        bail!("{}: the NPY header promises {n} points, more than the file's {bytes} bytes hold", path.display());
    }
    let values: Vec<f64> = if size == 4 {
        npy.into_vec::<f32>().map(|v| v.into_iter().map(f64::from).collect())
    } else {
        npy.into_vec::<f64>()
    }
    .map_err(|e| anyhow!("{}: cannot read NPY data: {e}", path.display()))?;
    if values.len() != 3 * n {
        bail!("{}: NPY data holds {} values; the header promises {}", path.display(), values.len(), 3 * n);
    }
    Ok(match order {
        npyz::Order::C => values.chunks_exact(3).map(|c| Point3::new(c[0], c[1], c[2])).collect(),
        npyz::Order::Fortran => (0..n).map(|i| Point3::new(values[i], values[n + i], values[2 * n + i])).collect(),
    })
}

/// Writes a cloud as binary little-endian PLY with float `x y z`.
pub fn write_ply(path: &Path, points: &[Point3<f64>]) -> Result<()> {
    let mut ply = Ply::<DefaultElement>::new();
    ply.header.encoding = Encoding::BinaryLittleEndian;
    let mut vertex = ElementDef::new("vertex".to_string());
    for axis in ["x", "y", "z"] {
        vertex.properties.add(PropertyDef::new(axis.to_string(), PropertyType::Scalar(ScalarType::Float)));
    }
    ply.header.elements.add(vertex);
    let rows = points
        .iter()
        .map(|p| {
            let mut e = DefaultElement::new();
            for (axis, v) in ["x", "y", "z"].into_iter().zip(p.iter()) {
                e.insert(axis.to_string(), Property::Float(*v as f32));
            }
            e
        })
        .collect();
    ply.payload.insert("vertex".to_string(), rows);
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    ply_rs_bw::writer::Writer::new()
        .write_ply(&mut BufWriter::new(file), &mut ply)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Writes a float32 array of the given shape, C order.
pub fn write_npy_f32(path: &Path, shape: &[u64], values: &[f32]) -> Result<()> {
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = npyz::WriteOptions::new()
        .default_dtype()
        .shape(shape)
        .writer(BufWriter::new(file))
        .begin_nd()
        .with_context(|| format!("cannot write {}", path.display()))?;
    w.extend(values.iter().copied()).with_context(|| format!("cannot write {}", path.display()))?;
    w.finish().with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ply_round_trip_and_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.ply");
        let pts = vec![Point3::new(0.5, -1.25, 2.0), Point3::new(f64::NAN, 0.0, 1.0)];
        write_ply(&path, &pts).unwrap();
        let back = read_cloud(&path).unwrap();
        assert_eq!(back[0], pts[0]);
        assert!(back[1].x.is_nan());
        let bad = dir.path().join("bad.ply");
        std::fs::write(&bad, "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nend_header\n1\n").unwrap();
        let err = read_cloud(&bad).unwrap_err().to_string();
        assert!(err.contains("no property 'y'"), "{err}");
        // A real PLY under another extension: refused by its name.
        let xyz = dir.path().join("c.xyz");
        std::fs::copy(&path, &xyz).unwrap();
        let err = read_cloud(&xyz).unwrap_err().to_string();
        assert!(err.contains("unsupported cloud format"), "{err}");
        // More data than the header's count: an error, not the first points.
        let long = dir.path().join("long.ply");
        let header = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
        std::fs::write(&long, format!("{header}0 0 0\n1 1 1\n2 2 2\n")).unwrap();
        let err = read_cloud(&long).unwrap_err().to_string();
        assert!(err.contains("data follows the 2 vertices"), "{err}");
        std::fs::write(&long, format!("{header}0 0 0\n1 1 1\n\n  \n")).unwrap();
        assert_eq!(read_cloud(&long).unwrap().len(), 2, "trailing whitespace is fine");
        // A binary file with a byte too many (as a CRLF copy adds them).
        let mut bytes = std::fs::read(&path).unwrap();
        bytes.push(b'\r');
        std::fs::write(&long, bytes).unwrap();
        assert!(read_cloud(&long).unwrap_err().to_string().contains("data follows"));
    }

    /// An NPY file of two floats whose header says `shape` (format 1.0).
    fn npy_claiming(shape: &str, fortran: bool) -> Vec<u8> {
        let order = if fortran { "True" } else { "False" };
        let mut header = format!("{{'descr': '<f4', 'fortran_order': {order}, 'shape': {shape}, }}");
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend((header.len() as u16).to_le_bytes());
        out.extend(header.as_bytes());
        out.extend([1.0f32, 2.0].iter().flat_map(|v| v.to_le_bytes()));
        out
    }

    #[test]
    fn an_npy_header_promising_more_than_the_file_holds_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.npy");
        write_npy_f32(&path, &[2, 3], &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        assert_eq!(read_cloud(&path).unwrap()[1], Point3::new(3.0, 4.0, 5.0));
        // 3 × 6148914691236517206 wraps to 2 in 64 bits: the two floats
        // there would have passed a wrapped count check.
        // As a list too, which npyz also reads (and multiplied out unchecked).
        for (shape, fortran) in [
            ("(6148914691236517206, 3)", true),
            ("(6148914691236517206, 3)", false),
            ("[6148914691236517206, 3]", false),
            ("(1000, 3)", false),
        ] {
            std::fs::write(&path, npy_claiming(shape, fortran)).unwrap();
            let err = read_cloud(&path).unwrap_err().to_string();
            assert!(err.contains("more than the file"), "{shape}: {err}");
        }
        // A shape the guard cannot read is refused, not let through to npyz.
        std::fs::write(&path, npy_claiming("(two, 3)", false)).unwrap();
        let err = read_cloud(&path).unwrap_err().to_string();
        assert!(err.contains("cannot read the NPY header's shape"), "{err}");
        // Within the file's bytes but not whole points (two floats, (1, 3)):
        // the count check after the dtype.
        std::fs::write(&path, npy_claiming("(1, 3)", false)).unwrap();
        let err = read_cloud(&path).unwrap_err().to_string();
        assert!(err.contains("promises 1 points") || err.contains("cannot read NPY data"), "{err}");
        // 1000 float16 points (6000 bytes of data): the dtype is named as
        // the cause, not a promise the file breaks (at 4 bytes a value the
        // guard took them for 12 000).
        let mut f2 = npy_claiming("(1000, 3)", false);
        let at = f2.windows(3).position(|w| w == b"<f4").unwrap();
        f2[at + 2] = b'2';
        f2.extend(vec![0u8; 6000 - 8]);
        std::fs::write(&path, f2).unwrap();
        let err = read_cloud(&path).unwrap_err().to_string();
        assert!(err.contains("is not float32 or float64"), "{err}");
    }
}
