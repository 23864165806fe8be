//! MCAP logs of the daemon: every request and response (protobuf, with the
//! `jpp.v1` descriptor set as schema), every input cloud as
//! `foxglove.PointCloud` and every plan as `foxglove.SceneUpdate`, so a log
//! opens in Foxglove and shows the scene.
//!
//! Files are chunked and zstd-compressed; a chunk is closed after every
//! response, so a crash loses at most what was being written and `mcap
//! recover` restores the rest. A new file is started when one passes its
//! size limit.
//!
//! Topics ([`topic`]): a request and its response carry the same MCAP
//! `sequence`, which is how `jpp replay` pairs them.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result};
use foxglove::Encode;
use foxglove::messages as fg;
use jpp_core::planner::{HandArm, SpherePoses};
use nalgebra::{Isometry3, Point3};

use super::config::LogConfig;
use crate::api::{self, pb};

/// The log's topics.
pub mod topic {
    /// `jpp.v1.PlanRequest`.
    pub const PLAN_REQUEST: &str = "/jpp/plan/request";
    /// `jpp.v1.PlanResponse`.
    pub const PLAN_RESPONSE: &str = "/jpp/plan/response";
    /// `jpp.v1.SceneUpdate`.
    pub const SCENE_UPDATE: &str = "/jpp/scene/update";
    /// `jpp.v1.SceneUpdateResponse`.
    pub const SCENE_RESPONSE: &str = "/jpp/scene/update_response";
    /// `jpp.v1.ServiceStatus` (answers to status queries).
    pub const STATUS: &str = "/jpp/status";
    /// A query payload that is not the protobuf it should be (raw bytes,
    /// no schema); the error reply is on the response topic.
    pub const MALFORMED: &str = "/jpp/malformed";
    /// `foxglove.PointCloud` of each request's object.
    pub const OBJECT_CLOUD: &str = "/jpp/cloud/object";
    /// `foxglove.PointCloud` of each place cloud received.
    pub const PLACE_CLOUD: &str = "/jpp/cloud/place";
    /// `foxglove.PointCloud` of each grasp cloud received.
    pub const GRASP_CLOUD: &str = "/jpp/cloud/grasp";
    /// `foxglove.SceneUpdate` of each plan.
    pub const PLAN_SCENE: &str = "/jpp/plan/scene";
}

/// A writer that tells how many bytes its file has (through `len`, which
/// the log keeps while the MCAP writer owns this).
struct Counted<W> {
    inner: W,
    pos: u64,
    len: Arc<AtomicU64>,
}

impl<W: Write> Write for Counted<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.pos += n as u64;
        self.len.fetch_max(self.pos, Ordering::Relaxed);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl<W: Seek> Seek for Counted<W> {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        self.pos = self.inner.seek(to)?;
        Ok(self.pos)
    }
}

type McapWriter = mcap::Writer<Counted<BufWriter<File>>>;

struct Open {
    writer: McapWriter,
    len: Arc<AtomicU64>,
    path: PathBuf,
    channels: HashMap<String, u16>,
}

/// A rotating MCAP log, shared by the daemon's threads.
pub struct McapLog {
    dir: PathBuf,
    stem: String,
    max_bytes: u64,
    options: mcap::WriteOptions,
    state: Mutex<(Option<Open>, usize)>,
    files: Mutex<Vec<PathBuf>>,
    metadata: BTreeMap<String, String>,
}

/// Name of the metadata record that opens every file: who wrote it, with
/// which configuration (keys `daemon_id`, `version`, `config_toml`).
pub const DAEMON_METADATA: &str = "jpp.daemon";

fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

/// What a log message is: a topic with its schema.
struct Kind<'a> {
    topic: &'a str,
    schema: Option<(&'a str, &'a str, &'a [u8])>,
    encoding: &'a str,
}

impl McapLog {
    /// A log in `cfg.dir` (created if needed), or `None` when logging is
    /// off. `stem` starts the file names (`<stem>-<n>.mcap`); every file
    /// starts with `metadata` as a [`DAEMON_METADATA`] record.
    pub fn open(cfg: &LogConfig, stem: &str, metadata: BTreeMap<String, String>) -> Result<Option<Self>> {
        if cfg.dir.as_os_str().is_empty() {
            return Ok(None);
        }
        std::fs::create_dir_all(&cfg.dir).with_context(|| format!("creating log folder {}", cfg.dir.display()))?;
        let compression = (cfg.compression == "zstd").then_some(mcap::Compression::Zstd);
        let options = mcap::WriteOptions::new()
            .compression(compression)
            .chunk_size(Some(cfg.chunk_kb * 1024))
            .profile("")
            .library(concat!("jpp ", env!("CARGO_PKG_VERSION")));
        let log = Self {
            dir: cfg.dir.clone(),
            stem: stem.to_string(),
            max_bytes: (cfg.max_file_mb * 1024.0 * 1024.0) as u64,
            options,
            state: Mutex::new((None, 0)),
            files: Mutex::new(vec![]),
            metadata,
        };
        log.with(|_| Ok(()))?;
        Ok(Some(log))
    }

    /// The files written so far, the current one last.
    pub fn files(&self) -> Vec<PathBuf> {
        self.files.lock().map(|f| f.clone()).unwrap_or_default()
    }

    /// Runs `f` on the open file, opening one first if needed.
    fn with(&self, f: impl FnOnce(&mut Open) -> Result<()>) -> Result<()> {
        let mut st = self.state.lock().unwrap_or_else(|p| p.into_inner());
        if st.0.is_none() {
            st.1 += 1;
            let path = self.dir.join(format!("{}-{:03}.mcap", self.stem, st.1));
            let file = File::create(&path).with_context(|| format!("creating {}", path.display()))?;
            let len = Arc::new(AtomicU64::new(0));
            let counted = Counted { inner: BufWriter::new(file), pos: 0, len: len.clone() };
            let mut writer = self.options.clone().create(counted).with_context(|| format!("{}", path.display()))?;
            let record = mcap::records::Metadata { name: DAEMON_METADATA.into(), metadata: self.metadata.clone() };
            writer.write_metadata(&record).with_context(|| format!("{}", path.display()))?;
            if let Ok(mut files) = self.files.lock() {
                files.push(path.clone());
            }
            st.0 = Some(Open { writer, len, path, channels: HashMap::new() });
        }
        let open = st.0.as_mut().ok_or_else(|| anyhow::anyhow!("log closed"))?;
        if let Err(e) = f(open) {
            // mcap's writer refuses every write after a failed one (a full
            // disk, say): the file is finished as far as it will go, and the
            // next message starts a new one.
            if let Some(broken) = st.0.take() {
                let _ = finish(broken);
            }
            return Err(e);
        }
        // The chunk being built is in memory: the file holds what came before.
        let full = open.len.load(Ordering::Relaxed) > self.max_bytes;
        if full && let Some(done) = st.0.take() {
            finish(done)?;
        }
        Ok(())
    }

    fn write(&self, kind: Kind<'_>, sequence: u32, data: &[u8]) -> Result<()> {
        self.with(|open| {
            let channel_id = match open.channels.get(kind.topic) {
                Some(&id) => id,
                None => {
                    let schema_id = match kind.schema {
                        Some((name, enc, bytes)) => open.writer.add_schema(name, enc, bytes)?,
                        None => 0,
                    };
                    let id = open.writer.add_channel(schema_id, kind.topic, kind.encoding, &BTreeMap::new())?;
                    open.channels.insert(kind.topic.to_string(), id);
                    id
                }
            };
            let t = now_ns();
            let header = mcap::records::MessageHeader { channel_id, sequence, log_time: t, publish_time: t };
            open.writer.write_to_known_channel(&header, data)?;
            Ok(())
        })
    }

    /// Logs a `jpp.v1` message under its full name, e.g. `jpp.v1.PlanRequest`.
    pub fn proto<M: prost::Message + prost::Name>(&self, topic: &str, sequence: u32, msg: &M) -> Result<()> {
        let name = M::full_name();
        let kind = Kind { topic, schema: Some((&name, "protobuf", api::DESCRIPTOR_SET)), encoding: "protobuf" };
        self.write(kind, sequence, &msg.encode_to_vec())
    }

    /// Logs a payload that could not be decoded.
    pub fn malformed(&self, sequence: u32, bytes: &[u8]) -> Result<()> {
        self.write(
            Kind { topic: topic::MALFORMED, schema: None, encoding: "application/octet-stream" },
            sequence,
            bytes,
        )
    }

    fn foxglove<M: Encode>(&self, topic: &str, sequence: u32, msg: &M) -> Result<()> {
        let schema = M::get_schema().ok_or_else(|| anyhow::anyhow!("no schema for {topic}"))?;
        let mut buf = Vec::with_capacity(msg.encoded_len().unwrap_or(256));
        msg.encode(&mut buf).map_err(|e| anyhow::anyhow!("encoding {topic}: {e}"))?;
        let encoding = M::get_message_encoding();
        let kind = Kind { topic, schema: Some((&schema.name, &schema.encoding, &schema.data)), encoding: &encoding };
        self.write(kind, sequence, &buf)
    }

    /// Logs a cloud as `foxglove.PointCloud` (x, y, z float32).
    pub fn cloud(&self, topic: &str, sequence: u32, points: &[Point3<f64>]) -> Result<()> {
        let cloud = api::cloud_message(points, None);
        let field = |name: &str, offset| fg::PackedElementField {
            name: name.into(),
            offset,
            r#type: fg::packed_element_field::NumericType::Float32 as i32,
        };
        let msg = fg::PointCloud {
            timestamp: Some(timestamp()),
            frame_id: "world".into(),
            pose: Some(fg_pose(&Isometry3::identity())),
            point_stride: 12,
            fields: vec![field("x", 0), field("y", 4), field("z", 8)],
            data: cloud.data.into(),
        };
        self.foxglove(topic, sequence, &msg)
    }

    /// Logs a plan's scene as `foxglove.SceneUpdate`.
    pub fn plan_scene(&self, sequence: u32, scene: &fg::SceneUpdate) -> Result<()> {
        self.foxglove(topic::PLAN_SCENE, sequence, scene)
    }

    /// Closes the current chunk and writes it out.
    pub fn flush(&self) -> Result<()> {
        let mut st = self.state.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(open) = st.0.as_mut()
            && let Err(e) = open.writer.flush()
        {
            let path = open.path.display().to_string();
            // As for a failed write (`with`): the next message starts a new file.
            if let Some(broken) = st.0.take() {
                let _ = finish(broken);
            }
            return Err(e).context(path);
        }
        Ok(())
    }

    /// Writes the summary and closes the file; later messages start a new one.
    pub fn close(&self) -> Result<()> {
        let mut st = self.state.lock().unwrap_or_else(|p| p.into_inner());
        match st.0.take() {
            Some(open) => finish(open),
            None => Ok(()),
        }
    }
}

fn finish(mut open: Open) -> Result<()> {
    open.writer.finish().with_context(|| format!("{}", open.path.display()))?;
    open.writer.into_inner().inner.flush()?;
    Ok(())
}

fn timestamp() -> fg::Timestamp {
    let ns = now_ns();
    fg::Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn fg_pose(x: &Isometry3<f64>) -> fg::Pose {
    let q = x.rotation.into_inner();
    fg::Pose {
        position: Some(fg::Vector3 { x: x.translation.x, y: x.translation.y, z: x.translation.z }),
        orientation: Some(fg::Quaternion { x: q.i, y: q.j, z: q.k, w: q.w }),
    }
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Option<fg::Color> {
    Some(fg::Color { r, g, b, a })
}

/// The Foxglove scene of a plan: the object at grasp and at place (its
/// points), the arm and hand at both (their collision spheres) and the
/// palm's path over the trajectory (a line strip).
pub fn plan_scene(robot: &HandArm, object: &[Point3<f64>], plan: &pb::Plan) -> fg::SceneUpdate {
    let stamp = Some(timestamp());
    let entity = |id: &str| fg::SceneEntity {
        timestamp: stamp,
        frame_id: "world".into(),
        id: id.into(),
        frame_locked: false,
        ..Default::default()
    };
    let step = object.len().div_ceil(400).max(1);
    let dots = |x: &Isometry3<f64>, c| -> Vec<fg::SpherePrimitive> {
        object
            .iter()
            .step_by(step)
            .map(|p| fg::SpherePrimitive {
                pose: Some(fg_pose(&Isometry3::from_parts((x * p).coords.into(), Default::default()))),
                size: Some(fg::Vector3 { x: 0.006, y: 0.006, z: 0.006 }),
                color: c,
            })
            .collect()
    };
    let mut entities = vec![];
    let place = api::pose_from(plan.place_transform.as_ref(), "place").unwrap_or_default();
    let mut e = entity("object/grasp");
    e.spheres = dots(&Isometry3::identity(), color(0.95, 0.55, 0.1, 1.0));
    entities.push(e);
    let mut e = entity("object/place");
    e.spheres = dots(&place, color(0.2, 0.8, 0.3, 1.0));
    entities.push(e);
    let mut poses = SpherePoses::default();
    for (id, q, c) in [
        ("robot/grasp", &plan.q_grasp, color(0.2, 0.4, 0.9, 0.5)),
        ("robot/place", &plan.q_place, color(0.6, 0.3, 0.9, 0.5)),
    ] {
        if robot.spheres(q, plan.preshape, &mut poses).is_err() {
            continue;
        }
        let mut e = entity(id);
        e.spheres = poses
            .centers
            .iter()
            .zip(robot.radii())
            .map(|(p, r)| fg::SpherePrimitive {
                pose: Some(fg_pose(&Isometry3::from_parts(p.coords.into(), Default::default()))),
                size: Some(fg::Vector3 { x: 2.0 * r, y: 2.0 * r, z: 2.0 * r }),
                color: c,
            })
            .collect();
        entities.push(e);
    }
    let mut path = entity("trajectory");
    for s in &plan.trajectory {
        let dof = s.dof as usize;
        if dof == 0 {
            continue;
        }
        let points: Vec<fg::Point3> = s
            .positions
            .chunks_exact(dof)
            .filter_map(|q| robot.palm(q).ok())
            .map(|x| fg::Point3 { x: x.translation.x, y: x.translation.y, z: x.translation.z })
            .collect();
        path.lines.push(fg::LinePrimitive {
            r#type: fg::line_primitive::Type::LineStrip as i32,
            pose: Some(fg_pose(&Isometry3::identity())),
            thickness: 0.004,
            scale_invariant: false,
            points,
            color: if s.carrying { color(0.2, 0.8, 0.3, 1.0) } else { color(0.9, 0.9, 0.9, 1.0) },
            colors: vec![],
            indices: vec![],
        });
    }
    entities.push(path);
    fg::SceneUpdate { deletions: vec![], entities }
}

/// The log files in a folder: by daemon (the `jpp-<daemon id>-` prefix),
/// and each daemon's oldest first (by the number after it, so that
/// `-1000` comes after `-999`).
pub fn log_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    let key = |p: &PathBuf| {
        let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        match stem.rsplit_once('-').and_then(|(run, n)| Some((run.to_string(), n.parse::<u64>().ok()?))) {
            Some((run, n)) => (run, n, stem),
            None => (stem.clone(), 0, stem),
        }
    };
    out.sort_by_cached_key(key);
    Ok(out)
}

/// The [`DAEMON_METADATA`] record of a log file, if it has one. Read
/// from the start, so a file cut short by a crash still gives it; only
/// the first MiB is read, since [`McapLog`] writes it first (a log file may
/// hold hundreds of MB).
pub fn daemon_metadata(path: &Path) -> Result<Option<BTreeMap<String, String>>> {
    use std::io::Read;
    let mut bytes = vec![];
    File::open(path)
        .and_then(|f| f.take(1 << 20).read_to_end(&mut bytes))
        .with_context(|| format!("reading {}", path.display()))?;
    let reader = mcap::read::LinearReader::new(&bytes).with_context(|| format!("{}", path.display()))?;
    for record in reader {
        match record {
            Ok(mcap::records::Record::Metadata(m)) if m.name == DAEMON_METADATA => return Ok(Some(m.metadata)),
            Ok(_) => {}
            Err(_) => break, // the end of a file cut short
        }
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta() -> BTreeMap<String, String> {
        BTreeMap::from([("daemon_id".to_string(), "d1".to_string())])
    }

    fn config(dir: &Path, max_file_mb: f64) -> LogConfig {
        LogConfig { dir: dir.to_path_buf(), max_file_mb, chunk_kb: 64, compression: "zstd".into() }
    }

    fn cloud(n: usize, k: usize) -> Vec<Point3<f64>> {
        (0..n).map(|i| Point3::new(i as f64 * 1e-3, k as f64, 0.5)).collect()
    }

    fn messages(path: &Path) -> (Vec<(String, u32)>, bool) {
        let bytes = std::fs::read(path).unwrap();
        let mut out = vec![];
        let mut clean = true;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            match m {
                Ok(m) => out.push((m.channel.topic.clone(), m.sequence)),
                Err(_) => {
                    clean = false;
                    break;
                }
            }
        }
        (out, clean)
    }

    #[test]
    fn files_rotate_by_size_and_each_is_complete() {
        let dir = tempfile::tempdir().unwrap();
        // Uncompressed, so that sizes are known: 24 kB a cloud, 100 kB a file.
        let cfg = LogConfig { compression: "none".into(), ..config(dir.path(), 0.1) };
        let log = McapLog::open(&cfg, "t", meta()).unwrap().unwrap();
        for k in 0..40 {
            log.cloud(topic::PLACE_CLOUD, k, &cloud(2000, k as usize)).unwrap();
            log.proto(topic::STATUS, k, &pb::ServiceStatus { daemon_id: format!("d{k}"), ..Default::default() })
                .unwrap();
        }
        log.close().unwrap();
        let files = log.files();
        assert!((8..=11).contains(&files.len()), "960 kB in 100 kB files: {} files", files.len());
        assert_eq!(files, log_files(dir.path()).unwrap());
        let mut seen = vec![];
        for f in &files {
            let bytes = std::fs::read(f).unwrap();
            assert!(mcap::Summary::read(&bytes).unwrap().is_some(), "{} has no summary", f.display());
            let (m, clean) = messages(f);
            assert!(clean);
            seen.extend(m);
            assert_eq!(daemon_metadata(f).unwrap(), Some(meta()), "every file says who wrote it");
            // A file ends at the first chunk past the limit.
            assert!(std::fs::metadata(f).unwrap().len() < 100 * 1024 + 64 * 1024 + 30 * 1024);
        }
        assert_eq!(seen.len(), 80, "no message lost at a rotation");
        let seqs: Vec<u32> = seen.iter().filter(|(t, _)| t == topic::STATUS).map(|(_, s)| *s).collect();
        assert_eq!(seqs, (0..40).collect::<Vec<_>>());
    }

    #[test]
    fn the_metadata_is_found_in_a_file_longer_than_what_is_read() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = LogConfig { compression: "none".into(), ..config(dir.path(), 256.0) };
        let log = McapLog::open(&cfg, "big", meta()).unwrap().unwrap();
        for k in 0..60 {
            log.cloud(topic::PLACE_CLOUD, k, &cloud(2000, k as usize)).unwrap();
        }
        log.close().unwrap();
        let path = &log.files()[0];
        assert!(std::fs::metadata(path).unwrap().len() > 1 << 20, "more than the MiB read");
        assert_eq!(daemon_metadata(path).unwrap(), Some(meta()));
    }

    #[test]
    fn after_a_crash_every_flushed_message_can_be_read() {
        let dir = tempfile::tempdir().unwrap();
        let log = McapLog::open(&config(dir.path(), 256.0), "crash", meta()).unwrap().unwrap();
        for k in 0..5 {
            log.proto(topic::PLAN_REQUEST, k, &pb::PlanRequest { request_id: format!("r{k}"), ..Default::default() })
                .unwrap();
            log.flush().unwrap();
        }
        log.proto(topic::PLAN_REQUEST, 5, &pb::PlanRequest::default()).unwrap();
        let path = log.files()[0].clone();
        // The process dies: no summary, no footer, the last chunk unwritten.
        std::mem::forget(log);
        let bytes = std::fs::read(&path).unwrap();
        assert!(mcap::Summary::read(&bytes).is_err() || mcap::Summary::read(&bytes).unwrap().is_none());
        let (m, clean) = messages(&path);
        assert!(!clean, "a crashed file ends early");
        assert_eq!(m.iter().map(|(_, s)| *s).collect::<Vec<_>>(), vec![0, 1, 2, 3, 4]);
        assert_eq!(daemon_metadata(&path).unwrap(), Some(meta()));
    }

    #[test]
    fn after_a_failed_write_the_next_message_starts_a_new_file() {
        let dir = tempfile::tempdir().unwrap();
        let log = McapLog::open(&config(dir.path(), 256.0), "full", meta()).unwrap().unwrap();
        log.proto(topic::PLAN_REQUEST, 1, &pb::PlanRequest::default()).unwrap();
        // A write that fails as on a full disk, after which mcap's writer
        // would refuse every other.
        assert!(log.with(|_| Err(anyhow::anyhow!("no space left on device"))).is_err());
        log.proto(topic::PLAN_REQUEST, 2, &pb::PlanRequest::default()).unwrap();
        log.close().unwrap();
        let files = log.files();
        assert_eq!(files.len(), 2, "{files:?}");
        for (f, seq) in files.iter().zip([1, 2]) {
            let (m, clean) = messages(f);
            assert!(clean);
            assert_eq!(m, vec![(topic::PLAN_REQUEST.to_string(), seq)]);
            assert_eq!(daemon_metadata(f).unwrap(), Some(meta()));
        }
    }

    #[test]
    fn log_files_are_ordered_by_daemon_then_by_number() {
        let dir = tempfile::tempdir().unwrap();
        for name in ["jpp-b-001.mcap", "jpp-a-1000.mcap", "jpp-a-999.mcap", "jpp-a-002.mcap", "notes.txt"] {
            std::fs::write(dir.path().join(name), b"").unwrap();
        }
        let names: Vec<String> = log_files(dir.path())
            .unwrap()
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["jpp-a-002.mcap", "jpp-a-999.mcap", "jpp-a-1000.mcap", "jpp-b-001.mcap"]);
    }

    #[test]
    fn logging_off_is_none() {
        let cfg = LogConfig { dir: PathBuf::new(), ..LogConfig::default() };
        assert!(McapLog::open(&cfg, "x", meta()).unwrap().is_none());
    }
}
