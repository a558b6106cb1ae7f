//! Recorded data as a source: a rosbag2 MCAP recording (realsense-ros
//! topics, or the simulator's bags, which use the same names) replayed into
//! the perception stages' inputs, with the ground truth and ideal warnings
//! where the recording carries `/pedrisk/ground_truth`.
//!
//! A reader thread decodes the file and hands complete frames over a
//! bounded channel (two frames), so decompression and decoding overlap the
//! pipeline and memory stays at a few frames. A frame is the depth images
//! sharing a stamp; it is complete when a depth image with a later stamp
//! (or the end of the file) arrives, and carries the IMU samples read since
//! its images (the simulator's convention: samples up to the next frame). A
//! camera with no image in a frame is absent (the pipeline runs degraded);
//! a depth image older than the current frame is dropped and counted.
//! Camera models come from each camera's CameraInfo and the tf_static pose
//! of its image's frame id.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};

use bevy_ecs::prelude::*;
use glam::{DVec2, DVec3};
use pedrisk_components::perception::DepthImageIn;
use pedrisk_components::{FrameClock, MetricParams, StructureLine, TruthObject};
use pedrisk_core::{FrameSource, FrameSourcePlugin, SensorFrame};
use pedrisk_systems::metrics::ideal_warning;

use crate::bag_reader::{BagMessage, mcap_file, read_messages, read_summary, read_topic_indexed, topics as bag_topics};
use crate::ros2::cdr::Wire;
use crate::ros2::decode::{self, CameraInfo, ImageU16, camera_model, stamp_s};
use crate::ros2::imu_unite::ImuUniter;
use crate::ros2::tf_tree::TfTree;
use crate::sim_record::{GROUND_TRUTH_TOPIC, TF_STATIC_TOPIC, depth_topic, imu_topic, mask_topic};

/// What the replay is asked to read: the rig's camera names (whose
/// realsense-ros default topics are looked for first), cameras named on the
/// command line, and the base frame.
#[derive(Clone, Debug, Default)]
pub struct ReplayTopics {
    pub cameras: Vec<String>,
    pub imu_camera: String,
    /// The tf frame that is the ego frame: each camera's pose is the
    /// `/tf_static` chain from it to the camera's optical frame.
    pub base_frame: String,
    /// `--camera NAME=TOPIC`: exactly these cameras, their depth topics
    /// (CameraInfo beside each: the same namespace's `camera_info`).
    pub explicit: Vec<(String, String)>,
}

/// The tf frame taken as the ego frame unless told otherwise (REP 105).
pub const DEFAULT_BASE_FRAME: &str = "base_link";

/// Depth topics a driver publishes, by suffix (realsense-ros: rectified, or
/// raw; image transport's compressedDepth beside either).
pub const DEPTH_SUFFIXES: [&str; 4] = [
    "/depth/image_rect_raw",
    "/depth/image_raw",
    "/depth/image_rect_raw/compressedDepth",
    "/depth/image_raw/compressedDepth",
];

/// One camera's topics in a recording.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CameraTopics {
    pub name: String,
    pub depth: String,
    pub info: String,
    pub mask: String,
}

/// The topics a replay reads from one recording, resolved from what it
/// holds ([`ReplayTopics::resolve`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ResolvedTopics {
    pub cameras: Vec<CameraTopics>,
    /// The IMU topics and the camera whose optical frame the IMU shares.
    pub imu: Option<(ImuTopics, usize)>,
    pub base_frame: String,
    /// How the cameras were found, for `inspect` and errors.
    pub how: &'static str,
}

/// Where a recording's IMU readings are.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ImuTopics {
    /// One `sensor_msgs/Imu` topic with both (realsense-ros `unite_imu_method`, the simulator).
    Combined(String),
    /// realsense-ros's default: `gyro/sample` and `accel/sample` apart, united by interpolation.
    Split { gyro: String, accel: String },
}

impl ImuTopics {
    /// Whether `topic` is one of them.
    pub fn has(&self, topic: &str) -> bool {
        match self {
            ImuTopics::Combined(t) => t == topic,
            ImuTopics::Split { gyro, accel } => gyro == topic || accel == topic,
        }
    }

    /// As `inspect` lists them.
    pub fn describe(&self) -> String {
        match self {
            ImuTopics::Combined(t) => t.clone(),
            ImuTopics::Split { gyro, accel } => format!("{gyro} + {accel} (united by interpolation)"),
        }
    }
}

/// The `camera_info` beside a depth topic (`…/depth/image_rect_raw` and
/// `…/depth/image_rect_raw/compressedDepth` → `…/depth/camera_info`).
pub fn info_beside(depth: &str) -> String {
    let base = depth.strip_suffix("/compressedDepth").or_else(|| depth.strip_suffix("/compressed")).unwrap_or(depth);
    match base.rsplit_once('/') {
        Some((ns, _)) => format!("{ns}/camera_info"),
        None => "camera_info".into(),
    }
}

/// A rig camera's depth topic in a recording: realsense-ros's default, or
/// its compressedDepth transport when only that was recorded.
fn rig_depth_topic(camera: &str, listed: &BTreeMap<String, String>) -> String {
    let plain = depth_topic(camera);
    let compressed = format!("{plain}/compressedDepth");
    if !listed.contains_key(&plain) && listed.contains_key(&compressed) { compressed } else { plain }
}

impl ReplayTopics {
    /// Which topics of a recording (topic → schema) the replay reads:
    /// 1. `--camera NAME=TOPIC`: exactly those;
    /// 2. else, when any rig camera's realsense-ros default topic
    ///    (`/camera/<name>/depth/image_rect_raw`) is there, the rig's cameras
    ///    (the simulator's bags, and drivers launched with the rig's names);
    /// 3. else every Image topic ending in `/depth/image_rect_raw` or
    ///    `/depth/image_raw` in any namespace, by topic name, each named by
    ///    the namespace segment before `/depth`.
    ///
    /// The IMU is the `imu` topic in a camera's namespace (the rig's IMU
    /// camera first), as realsense-ros publishes it with `unite_imu_method`,
    /// or else its `gyro/sample` and `accel/sample` (the driver's default).
    pub fn resolve(&self, listed: &BTreeMap<String, String>) -> Result<ResolvedTopics, String> {
        let camera = |name: &str, depth: &str| CameraTopics {
            name: name.to_string(),
            depth: depth.to_string(),
            info: info_beside(depth),
            mask: mask_topic(name),
        };
        let (cameras, how): (Vec<CameraTopics>, &'static str) = if !self.explicit.is_empty() {
            (self.explicit.iter().map(|(n, t)| camera(n, t)).collect(), "--camera")
        } else if self.cameras.iter().any(|c| listed.contains_key(&rig_depth_topic(c, listed))) {
            (self.cameras.iter().map(|c| camera(c, &rig_depth_topic(c, listed))).collect(), "the rig's camera names")
        } else {
            let found: Vec<CameraTopics> = listed
                .iter()
                .filter(|(t, schema)| {
                    DEPTH_SUFFIXES.iter().any(|s| t.ends_with(s))
                        && matches!(schema.as_str(), "sensor_msgs/msg/Image" | COMPRESSED_IMAGE)
                        // Both transports recorded: the raw one.
                        && !t.strip_suffix("/compressedDepth").is_some_and(|plain| listed.contains_key(plain))
                })
                .map(|(t, _)| {
                    let ns = &t[..t.rfind("/depth/").unwrap_or(0)];
                    let name = ns.rsplit('/').next().filter(|n| !n.is_empty()).unwrap_or("camera");
                    camera(name, t)
                })
                .collect();
            if found.is_empty() {
                let mut wanted: Vec<String> = self.cameras.iter().map(|c| depth_topic(c)).collect();
                wanted.push(format!("any sensor_msgs/msg/Image topic ending in {}", DEPTH_SUFFIXES.join(" or ")));
                return Err(format!(
                    "no depth images on any of {} (`pedrisk inspect` lists the file's topics; --camera NAME=TOPIC names them)",
                    wanted.join(", ")
                ));
            }
            (found, "discovered by topic name")
        };
        let mut names: Vec<&str> = cameras.iter().map(|c| c.name.as_str()).collect();
        names.sort_unstable();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(format!("two cameras are named {} (name them with --camera NAME=TOPIC)", w[0]));
        }
        // The IMU in a camera's namespace; the rig's IMU camera first.
        let order = cameras
            .iter()
            .enumerate()
            .filter(|(_, c)| c.name == self.imu_camera)
            .chain(cameras.iter().enumerate().filter(|(_, c)| c.name != self.imu_camera));
        let namespaces: Vec<(usize, String)> =
            order.map(|(i, c)| (i, c.depth[..c.depth.rfind("/depth/").unwrap_or(0)].to_string())).collect();
        let combined = namespaces.iter().map(|(i, ns)| (format!("{ns}/imu"), *i)).find(|(t, _)| listed.contains_key(t));
        let split = || {
            namespaces.iter().find_map(|(i, ns)| {
                let (gyro, accel) = (format!("{ns}/gyro/sample"), format!("{ns}/accel/sample"));
                (listed.contains_key(&gyro) && listed.contains_key(&accel))
                    .then_some((ImuTopics::Split { gyro, accel }, *i))
            })
        };
        let imu = combined.map(|(t, i)| (ImuTopics::Combined(t), i)).or_else(split).or_else(|| {
            // The rig's IMU camera's default topic, even without its depth (read as before).
            let i = cameras.iter().position(|c| c.name == self.imu_camera)?;
            Some((ImuTopics::Combined(imu_topic(&self.imu_camera)), i))
        });
        Ok(ResolvedTopics { cameras, imu, base_frame: self.base_frame.clone(), how })
    }
}

/// The schema of image transport's compressed images (compressedDepth, png).
pub const COMPRESSED_IMAGE: &str = "sensor_msgs/msg/CompressedImage";

impl ResolvedTopics {
    /// Whether a topic with `schema` (cdr) is what the replay reads on it;
    /// `Err` says what it expected. Topics it ignores are fine.
    pub fn check_schema(&self, topic: &str, schema: &str, encoding: &str) -> Result<(), &'static str> {
        let Some(want) = self.expected_schema(topic) else { return Ok(()) };
        let depth = self.camera_of(topic).is_some_and(|(_, k)| k == 0);
        let ok = Wire::of_encoding(encoding).is_some() && (schema == want || (depth && schema == COMPRESSED_IMAGE));
        if ok { Ok(()) } else { Err(want) }
    }

    /// The schema a topic the replay reads must have, or `None` for topics it ignores.
    pub fn expected_schema(&self, topic: &str) -> Option<&'static str> {
        if self.imu.as_ref().is_some_and(|(t, _)| t.has(topic)) {
            return Some("sensor_msgs/msg/Imu");
        }
        match self.camera_of(topic)? {
            (_, 1) => Some("sensor_msgs/msg/CameraInfo"),
            _ => Some("sensor_msgs/msg/Image"),
        }
    }

    fn camera_of(&self, topic: &str) -> Option<(usize, u8)> {
        self.cameras.iter().enumerate().find_map(|(i, c)| {
            if topic == c.depth {
                Some((i, 0))
            } else if topic == c.info {
                Some((i, 1))
            } else if topic == c.mask {
                Some((i, 2))
            } else {
                None
            }
        })
    }
}

/// Parses `--camera NAME=TOPIC`.
pub fn parse_camera_arg(arg: &str) -> Result<(String, String), String> {
    match arg.split_once('=') {
        Some((name, topic)) if !name.is_empty() && topic.starts_with('/') => Ok((name.to_string(), topic.to_string())),
        _ => Err(format!("--camera {arg:?}: expected NAME=/depth/topic, e.g. left=/vest/left/depth/image_rect_raw")),
    }
}

/// One frame as the reader thread hands it over.
#[derive(Debug, Default)]
pub struct ReplayFrame {
    pub t_ns: u64,
    pub cameras: Vec<DepthImageIn>,
    pub imu_camera: Option<usize>,
    pub imu: Vec<(f64, DVec3, DVec3)>,
}

/// What a replay found wrong in its file, for the summary.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct ReplayIssues {
    pub undecodable: u64,
    pub out_of_order: u64,
    pub frames_missing_a_camera: u64,
    /// Cameras of the rig with no depth topic in the file: the run is degraded to the others.
    pub missing_cameras: Vec<String>,
    /// IMU samples given to the pipeline (after uniting separate gyro and accel).
    pub imu_samples: u64,
}

struct Reader {
    topics: ResolvedTopics,
    infos: Vec<Option<CameraInfo>>,
    tf: TfTree,
    /// A camera pose that cannot be resolved: the replay stops with it.
    fatal: Option<String>,
    cur: Option<ReplayFrame>,
    img: ImageU16,
    issues: ReplayIssues,
}

impl Reader {
    /// Each camera's model from its CameraInfo and its pose from the tf
    /// tree; a broken chain is an error naming the missing link (an image
    /// before any `/tf_static` has no model yet, as before).
    fn models(&self, frame: &mut ReplayFrame, frame_ids: &[Option<String>]) -> Result<(), String> {
        for (c, cam) in frame.cameras.iter_mut().enumerate() {
            let pose = match frame_ids[c].as_ref() {
                Some(f) if !self.tf.is_empty() => Some(
                    self.tf
                        .resolve(&self.topics.base_frame, f)
                        .map_err(|e| format!("camera {}: {e}", self.topics.cameras[c].name))?,
                ),
                _ => None,
            };
            cam.model = match (&self.infos[c], pose) {
                (Some(info), Some(pose)) => Some(camera_model(info, &pose)),
                _ => None,
            };
            // An image whose size disagrees with its CameraInfo is unusable.
            if cam.model.is_some_and(|m| m.pixels() != cam.depth.len()) {
                cam.present = false;
            }
        }
        frame.imu_camera = self.topics.imu.as_ref().map(|(_, c)| *c).filter(|&c| {
            // The IMU shares that camera's optical frame (realsense-ros and the simulator).
            let name = &self.topics.cameras[c].name;
            let frames = ["imu", "gyro"].map(|k| format!("{name}_{k}_optical_frame"));
            frames.iter().any(|f| self.tf.contains(f)) || self.tf.is_empty()
        });
        Ok(())
    }
}

/// Reads `file` on a thread; frames arrive on the returned channel, then an
/// `Err` if the file was damaged, then the channel closes.
#[allow(clippy::expect_used, reason = "invariants: checked above")]
fn spawn_reader(
    file: PathBuf,
    topics: ResolvedTopics,
    issues: ReplayIssues,
) -> Receiver<Result<(ReplayFrame, ReplayIssues), String>> {
    let (tx, rx): (SyncSender<Result<(ReplayFrame, ReplayIssues), String>>, _) = sync_channel(2);
    std::thread::spawn(move || {
        let n = topics.cameras.len();
        let mut r = Reader {
            topics,
            infos: vec![None; n],
            tf: TfTree::default(),
            fatal: None,
            cur: None,
            img: ImageU16::default(),
            issues,
        };
        let mut wrong_schema: Option<String> = None;
        let mut frame_ids: Vec<Option<String>> = vec![None; n];
        let (imu_topic, gyro_topic, accel_topic) = match r.topics.imu.as_ref().map(|(t, _)| t) {
            Some(ImuTopics::Combined(t)) => (t.clone(), String::new(), String::new()),
            Some(ImuTopics::Split { gyro, accel }) => (String::new(), gyro.clone(), accel.clone()),
            None => Default::default(),
        };
        let mut uniter = ImuUniter::default();
        let mut united = Vec::new();
        let mut closed = false;
        let mut emit = |r: &mut Reader, frame: ReplayFrame, ids: &[Option<String>]| {
            let mut frame = frame;
            if r.fatal.is_some() {
                return;
            }
            if let Err(e) = r.models(&mut frame, ids) {
                r.fatal = Some(e);
                return;
            }
            if frame.cameras.iter().any(|c| !c.present) {
                r.issues.frames_missing_a_camera += 1;
            }
            if !closed && tx.send(Ok((frame, r.issues.clone()))).is_err() {
                closed = true;
            }
        };
        let result = read_messages(&file, |m| {
            if wrong_schema.is_some() || r.fatal.is_some() {
                return;
            }
            // Files without a summary were not checked when opened.
            if let Err(want) = r.topics.check_schema(m.topic, m.schema, m.encoding) {
                wrong_schema = Some(format!(
                    "{}: topic {} has schema {:?} ({}), expected {want} (cdr)",
                    file.display(),
                    m.topic,
                    m.schema,
                    m.encoding
                ));
                return;
            }
            let wire = Wire::of_encoding(m.encoding).unwrap_or_default();
            if m.topic == TF_STATIC_TOPIC {
                match decode::tf_message_in(m.data, wire) {
                    Ok(ts) => ts.into_iter().for_each(|(parent, child, t)| r.tf.insert(parent, child, t)),
                    Err(_) => r.issues.undecodable += 1,
                }
            } else if !imu_topic.is_empty() && m.topic == imu_topic {
                match decode::imu_in(m.data, wire) {
                    Ok(s) => {
                        if let Some(cur) = &mut r.cur {
                            let t = stamp_s(s.t_ns);
                            cur.imu.push((t, DVec3::from_array(s.gyro), DVec3::from_array(s.accel)));
                            r.issues.imu_samples += 1;
                        }
                    }
                    Err(_) => r.issues.undecodable += 1,
                }
            } else if !gyro_topic.is_empty() && (m.topic == gyro_topic || m.topic == accel_topic) {
                match decode::imu_in(m.data, wire) {
                    Ok(s) => {
                        let t = stamp_s(s.t_ns);
                        if m.topic == gyro_topic {
                            uniter.gyro(t, s.gyro, &mut united);
                        } else {
                            uniter.accel(t, s.accel, &mut united);
                        }
                        // Samples before the first image have no frame, as with a combined topic.
                        if let Some(cur) = &mut r.cur {
                            r.issues.imu_samples += united.len() as u64;
                            cur.imu.extend(
                                united.drain(..).map(|(t, g, a)| (t, DVec3::from_array(g), DVec3::from_array(a))),
                            );
                        }
                        united.clear();
                    }
                    Err(_) => r.issues.undecodable += 1,
                }
            } else if let Some((c, kind)) = r.topics.camera_of(m.topic) {
                match kind {
                    1 => match decode::camera_info_in(m.data, wire) {
                        Ok(info) => r.infos[c] = Some(info),
                        Err(_) => r.issues.undecodable += 1,
                    },
                    _ => {
                        let mut img = std::mem::take(&mut r.img);
                        let decoded = if kind == 0 && m.schema == COMPRESSED_IMAGE {
                            decode::compressed_depth_in(m.data, wire, &mut img)
                        } else {
                            decode::image_u16_in(m.data, wire, &mut img)
                        };
                        if decoded.is_err() || (kind == 0 && img.encoding != "16UC1") {
                            r.issues.undecodable += 1;
                            r.img = img;
                            return;
                        }
                        let t = img.t_ns;
                        if r.cur.as_ref().is_some_and(|f| t < f.t_ns) {
                            r.issues.out_of_order += 1;
                            r.img = img;
                            return;
                        }
                        if r.cur.as_ref().is_some_and(|f| t > f.t_ns) {
                            let done = r.cur.take().expect("checked above");
                            emit(&mut r, done, &frame_ids);
                        }
                        let cur = r.cur.get_or_insert_with(|| ReplayFrame {
                            t_ns: t,
                            cameras: (0..n).map(|_| DepthImageIn::default()).collect(),
                            ..ReplayFrame::default()
                        });
                        let cam = &mut cur.cameras[c];
                        if kind == 0 {
                            std::mem::swap(&mut cam.depth, &mut img.data);
                            cam.present = true;
                            frame_ids[c] = Some(img.frame_id.clone());
                        } else {
                            std::mem::swap(&mut cam.labels, &mut img.data);
                        }
                        r.img = img;
                    }
                }
            }
        });
        if let Some(mut done) = r.cur.take().filter(|_| wrong_schema.is_none()) {
            uniter.flush(&mut united);
            r.issues.imu_samples += united.len() as u64;
            done.imu.extend(united.drain(..).map(|(t, g, a)| (t, DVec3::from_array(g), DVec3::from_array(a))));
            emit(&mut r, done, &frame_ids);
        }
        let result = match wrong_schema.or_else(|| r.fatal.take().map(|e| format!("{}: {e}", file.display()))) {
            Some(e) => Err(e),
            None => result.map_err(|e| e.0),
        };
        if let Err(e) = result
            && !closed
        {
            let _ = tx.send(Err(e));
        }
    });
    rx
}

/// A recording opened for replay.
#[derive(Resource)]
pub struct ReplaySource {
    pub path: PathBuf,
    /// A Mutex only to make the resource Sync; one system locks it, uncontended.
    rx: std::sync::Mutex<Receiver<Result<(ReplayFrame, ReplayIssues), String>>>,
    /// Ground truth by stamp, with the ideal warnings, when the file has it.
    truth: BTreeMap<u64, Vec<TruthObject>>,
    pub fps: f64,
    pub frames: u64,
    pub issues: ReplayIssues,
    /// A damaged file: the frames before the damage were replayed.
    pub error: Option<String>,
    pending: Option<Result<(ReplayFrame, ReplayIssues), String>>,
    started: bool,
    expected_frames: u64,
}

impl ReplaySource {
    /// Opens `path` (a bag folder or an .mcap file). Reads the ground truth
    /// first (one pass over the file), then starts the frame reader.
    pub fn open(path: &Path, topics: ReplayTopics, fps: f64, metric: &MetricParams) -> Result<Self, crate::InputError> {
        let file = mcap_file(path)?;
        let name = file.display();
        let mut gt: Vec<decode::GroundTruth> = Vec::new();
        let mut issues = ReplayIssues::default();
        let mut keep_gt = |m: &BagMessage<'_>| {
            if let Ok(g) = decode::ground_truth_in(m.data, Wire::of_encoding(m.encoding).unwrap_or_default()) {
                gt.push(g);
            }
        };
        // Topic → (schema, encoding, messages when known).
        let mut listed: BTreeMap<String, (String, String, Option<u64>)> = BTreeMap::new();
        match read_summary(&file)? {
            // The index: schemas and counts without reading the data, and
            // the ground truth from its own chunks.
            Some(summary) => {
                for (topic, t) in bag_topics(&summary) {
                    listed.insert(topic, (t.schema, t.encoding, t.messages));
                }
                let has_gt = listed.get(GROUND_TRUTH_TOPIC).is_some_and(|t| t.2 != Some(0));
                if has_gt && read_topic_indexed(&file, &summary, GROUND_TRUTH_TOPIC, &mut keep_gt)?.is_none() {
                    read_messages(&file, |m| {
                        if m.topic == GROUND_TRUTH_TOPIC {
                            keep_gt(m)
                        }
                    })?;
                }
            }
            // No summary (a truncated file): one linear pass.
            None => {
                read_messages(&file, |m| {
                    if m.topic == GROUND_TRUTH_TOPIC {
                        keep_gt(m);
                    }
                    let e = listed
                        .entry(m.topic.to_string())
                        .or_insert_with(|| (m.schema.to_string(), m.encoding.to_string(), Some(0)));
                    e.2 = e.2.map(|n| n + 1);
                })?;
            }
        }
        let schemas: BTreeMap<String, String> = listed.iter().map(|(t, v)| (t.clone(), v.0.clone())).collect();
        let topics = topics.resolve(&schemas).map_err(|e| format!("{name}: {e}"))?;
        for (topic, (schema, encoding, _)) in &listed {
            if let Err(want) = topics.check_schema(topic, schema, encoding) {
                return Err(
                    format!("{name}: topic {topic} has schema {schema:?} ({encoding}), expected {want} (cdr)").into()
                );
            }
        }
        let depth_frames: Vec<u64> =
            topics.cameras.iter().map(|c| listed.get(&c.depth).map_or(0, |t| t.2.unwrap_or(1))).collect();
        issues.missing_cameras =
            topics.cameras.iter().zip(&depth_frames).filter(|(_, n)| **n == 0).map(|(c, _)| c.name.clone()).collect();
        if issues.missing_cameras.len() == topics.cameras.len() {
            let wanted: Vec<String> = topics.cameras.iter().map(|c| c.depth.clone()).collect();
            return Err(format!("{name}: no depth images on any of {}", wanted.join(", ")).into());
        }
        gt.sort_by_key(|g| g.t_ns);
        // Ideal warnings from the distance series of every object.
        let mut series: BTreeMap<u32, Vec<Option<f64>>> = BTreeMap::new();
        for (f, g) in gt.iter().enumerate() {
            for o in &g.objects {
                series.entry(o.id).or_insert_with(|| vec![None; gt.len()])[f] = Some(DVec2::from_array(o.p).length());
            }
        }
        let flags: BTreeMap<u32, Vec<bool>> =
            series.iter().map(|(id, d)| (*id, ideal_warning(d, fps, metric))).collect();
        let truth = gt
            .iter()
            .enumerate()
            .map(|(f, g)| {
                let objects = g
                    .objects
                    .iter()
                    .map(|o| {
                        let p = DVec2::from_array(o.p);
                        // Recordings carry each object's nearest point, not
                        // its footprint: recorded structure (kind 3) is
                        // scored as structure against that point
                        // (docs/perception.md).
                        let structure = (o.kind == 3).then_some(StructureLine { a: p, b: p, half_width: 0.0 });
                        TruthObject { id: o.id, p, ideal: flags[&o.id][f], structure, moving: None }
                    })
                    .collect();
                (g.t_ns, objects)
            })
            .collect();
        Ok(Self {
            path: file.clone(),
            rx: std::sync::Mutex::new(spawn_reader(file, topics, issues.clone())),
            truth,
            fps,
            frames: 0,
            issues,
            error: None,
            pending: None,
            started: false,
            expected_frames: depth_frames.iter().copied().max().unwrap_or(0),
        })
    }

    /// Frames the file should give (depth images of its busiest camera), for progress bars.
    pub fn expected_frames(&self) -> u64 {
        self.expected_frames
    }

    pub fn has_truth(&self) -> bool {
        !self.truth.is_empty()
    }

    /// Distinct ground-truth objects.
    pub fn objects(&self) -> usize {
        let ids: std::collections::BTreeSet<u32> = self.truth.values().flatten().map(|o| o.id).collect();
        ids.len()
    }
}

/// A rosbag2 recording as the pipeline's frame source.
pub type ReplaySourcePlugin = FrameSourcePlugin<ReplaySource>;

impl FrameSource for ReplaySource {
    fn next_frame(&mut self, out: SensorFrame<'_>) {
        ingest_replay_frame(self, out);
    }
}

fn ingest_replay_frame(src: &mut ReplaySource, out: SensorFrame<'_>) {
    let SensorFrame { frames, imu, clock, end, truth } = out;
    let recv = |src: &ReplaySource| match src.rx.lock() {
        Ok(rx) => rx.recv().ok(),
        Err(_) => None,
    };
    // One frame ahead, so that the last frame is known to be the last and
    // the stream ends with it (no frame is processed twice).
    let current = if src.started { src.pending.take() } else { recv(src) };
    src.started = true;
    src.pending = recv(src);
    if src.pending.is_none() || matches!(src.pending, Some(Err(_))) {
        end.0 = true;
    }
    if let Some(Err(e)) = &src.pending {
        src.error = Some(e.clone());
    }
    let frame = match current {
        Some(Ok((frame, issues))) => {
            src.issues = issues;
            frame
        }
        Some(Err(e)) => {
            src.error = Some(e);
            end.0 = true;
            frames.cameras.clear();
            truth.available = false;
            return;
        }
        None => {
            end.0 = true;
            frames.cameras.clear();
            truth.available = false;
            return;
        }
    };
    *clock = FrameClock { index: src.frames, t_ns: frame.t_ns, dt_s: 1.0 / src.fps };
    src.frames += 1;
    frames.cameras = frame.cameras;
    frames.imu_camera = frame.imu_camera;
    imu.samples = frame.imu;
    match src.truth.get(&frame.t_ns) {
        Some(objects) => {
            truth.available = true;
            truth.objects.clone_from(objects);
        }
        None => {
            truth.available = false;
            truth.objects.clear();
        }
    }
}
