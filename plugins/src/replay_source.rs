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
use pedrisk_components::{FrameClock, MetricParams, TruthObject};
use pedrisk_core::{FrameSource, FrameSourcePlugin, SensorFrame};
use pedrisk_systems::metrics::ideal_warning;

use crate::bag_reader::{BagMessage, mcap_file, read_messages, read_summary, read_topic_indexed, topics as bag_topics};
use crate::ros2::decode::{self, CameraInfo, ImageU16, camera_model, stamp_s};
use crate::ros2::tf_tree::TfTree;
use crate::sim_record::{GROUND_TRUTH_TOPIC, TF_STATIC_TOPIC, camera_info_topic, depth_topic, imu_topic, mask_topic};

/// Topic names: realsense-ros defaults for the cameras named in the rig.
#[derive(Clone, Debug)]
pub struct ReplayTopics {
    pub cameras: Vec<String>,
    pub imu_camera: String,
    /// The tf frame that is the ego frame: each camera's pose is the
    /// `/tf_static` chain from it to the camera's optical frame.
    pub base_frame: String,
}

/// The tf frame taken as the ego frame unless told otherwise (REP 105).
pub const DEFAULT_BASE_FRAME: &str = "base_link";

impl ReplayTopics {
    /// The schema a topic of the rig must have, or `None` for topics the replay ignores.
    pub fn expected_schema(&self, topic: &str) -> Option<&'static str> {
        if topic == imu_topic(&self.imu_camera) {
            return Some("sensor_msgs/msg/Imu");
        }
        match self.camera_of(topic)? {
            (_, 1) => Some("sensor_msgs/msg/CameraInfo"),
            _ => Some("sensor_msgs/msg/Image"),
        }
    }

    fn camera_of(&self, topic: &str) -> Option<(usize, u8)> {
        self.cameras.iter().enumerate().find_map(|(i, c)| {
            if topic == depth_topic(c) {
                Some((i, 0))
            } else if topic == camera_info_topic(c) {
                Some((i, 1))
            } else if topic == mask_topic(c) {
                Some((i, 2))
            } else {
                None
            }
        })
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
}

struct Reader {
    topics: ReplayTopics,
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
                        .map_err(|e| format!("camera {}: {e}", self.topics.cameras[c]))?,
                ),
                _ => None,
            };
            cam.model = match (&self.infos[c], pose) {
                (Some(info), Some(pose)) => Some(camera_model(info, &pose)),
                _ => None,
            };
            // An image whose size disagrees with its CameraInfo is unusable.
            if cam.model.is_some_and(|m| (m.width * m.height) as usize != cam.depth.len()) {
                cam.present = false;
            }
        }
        let imu = format!("{}_imu_optical_frame", self.topics.imu_camera);
        frame.imu_camera = self.topics.cameras.iter().position(|c| *c == self.topics.imu_camera).filter(|_| {
            // The IMU shares that camera's optical frame (realsense-ros and the simulator).
            self.tf.contains(&imu) || self.tf.is_empty()
        });
        Ok(())
    }
}

/// Reads `file` on a thread; frames arrive on the returned channel, then an
/// `Err` if the file was damaged, then the channel closes.
#[allow(clippy::expect_used, reason = "invariants: checked above")]
fn spawn_reader(
    file: PathBuf,
    topics: ReplayTopics,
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
        let imu_topic = imu_topic(&r.topics.imu_camera);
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
            if let Some(want) = r.topics.expected_schema(m.topic)
                && (m.schema != want || m.encoding != "cdr")
            {
                wrong_schema = Some(format!(
                    "{}: topic {} has schema {:?} ({}), expected {want} (cdr)",
                    file.display(),
                    m.topic,
                    m.schema,
                    m.encoding
                ));
                return;
            }
            if m.topic == TF_STATIC_TOPIC {
                match decode::tf_message(m.data) {
                    Ok(ts) => ts.into_iter().for_each(|(parent, child, t)| r.tf.insert(parent, child, t)),
                    Err(_) => r.issues.undecodable += 1,
                }
            } else if m.topic == imu_topic {
                match decode::imu(m.data) {
                    Ok(s) => {
                        if let Some(cur) = &mut r.cur {
                            let t = stamp_s(s.t_ns);
                            cur.imu.push((t, DVec3::from_array(s.gyro), DVec3::from_array(s.accel)));
                        }
                    }
                    Err(_) => r.issues.undecodable += 1,
                }
            } else if let Some((c, kind)) = r.topics.camera_of(m.topic) {
                match kind {
                    1 => match decode::camera_info(m.data) {
                        Ok(info) => r.infos[c] = Some(info),
                        Err(_) => r.issues.undecodable += 1,
                    },
                    _ => {
                        let mut img = std::mem::take(&mut r.img);
                        if decode::image_u16(m.data, &mut img).is_err() || (kind == 0 && img.encoding != "16UC1") {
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
        if let Some(done) = r.cur.take().filter(|_| wrong_schema.is_none()) {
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
        let mut depth_frames = vec![0u64; topics.cameras.len()];
        let mut issues = ReplayIssues::default();
        let mut keep_gt = |m: &BagMessage<'_>| {
            if let Ok(g) = decode::ground_truth(m.data) {
                gt.push(g);
            }
        };
        match read_summary(&file)? {
            // The index: schemas and counts without reading the data, and
            // the ground truth from its own chunks.
            Some(summary) => {
                let listed = bag_topics(&summary);
                for (topic, t) in &listed {
                    if let Some(want) = topics.expected_schema(topic)
                        && (t.schema != want || t.encoding != "cdr")
                    {
                        return Err(format!(
                            "{name}: topic {topic} has schema {:?} ({}), expected {want} (cdr)",
                            t.schema, t.encoding
                        )
                        .into());
                    }
                }
                for (c, cam) in topics.cameras.iter().enumerate() {
                    depth_frames[c] = match listed.get(&depth_topic(cam)) {
                        Some(t) => t.messages.unwrap_or(1),
                        None => 0,
                    };
                }
                let has_gt = listed.get(GROUND_TRUTH_TOPIC).is_some_and(|t| t.messages != Some(0));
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
                    } else if let Some((c, 0)) = topics.camera_of(m.topic) {
                        depth_frames[c] += 1;
                    }
                })?;
            }
        }
        issues.missing_cameras =
            topics.cameras.iter().zip(&depth_frames).filter(|(_, n)| **n == 0).map(|(c, _)| c.clone()).collect();
        if issues.missing_cameras.len() == topics.cameras.len() {
            let wanted: Vec<String> = topics.cameras.iter().map(|c| depth_topic(c)).collect();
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
                    .map(|o| TruthObject { id: o.id, p: DVec2::from_array(o.p), ideal: flags[&o.id][f] })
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
