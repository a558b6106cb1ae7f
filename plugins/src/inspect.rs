//! What a recording holds, without running it (`pedrisk inspect`): every
//! topic with its type, message count, rate and size; the `/tf_static`
//! tree; and what a replay would take from it: each camera's depth and
//! CameraInfo topics, its image frame and the pose the tf chain from the
//! base frame gives it (or why there is none), the IMU, the ground truth.
//!
//! One linear pass over the file; only `/tf_static`, CameraInfo and the
//! first image of each topic are decoded.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::{DQuat, EulerRot};

use crate::bag_reader::{mcap_file, read_messages};
use crate::replay_source::{ImuTopics, ReplayTopics};
use crate::ros2::cdr::Wire;
use crate::ros2::decode::{self, ImageU16};
use crate::ros2::msgs::Transform;
use crate::ros2::tf_tree::TfTree;
use crate::sim_record::{GROUND_TRUTH_TOPIC, TF_STATIC_TOPIC};

/// Counts and times of one topic.
#[derive(Clone, Debug, Default)]
pub struct TopicStats {
    pub schema: String,
    pub encoding: String,
    pub messages: u64,
    pub bytes: u64,
    pub first_ns: u64,
    pub last_ns: u64,
}

impl TopicStats {
    /// Messages per second over the topic's span (None with fewer than two).
    pub fn rate_hz(&self) -> Option<f64> {
        (self.messages > 1 && self.last_ns > self.first_ns)
            .then(|| (self.messages - 1) as f64 / ((self.last_ns - self.first_ns) as f64 * 1e-9))
    }
}

/// A recording's contents.
#[derive(Clone, Debug, Default)]
pub struct Inspection {
    pub file: PathBuf,
    pub topics: BTreeMap<String, TopicStats>,
    pub tf: TfTree,
    /// Frame id, encoding, width × height of each image topic's first message.
    pub images: BTreeMap<String, (String, String, u32, u32)>,
    /// width × height and whether undistorted, of each CameraInfo topic's last message.
    pub infos: BTreeMap<String, (u32, u32, bool)>,
    /// Messages that did not decode.
    pub undecodable: u64,
    /// Where the file is damaged: everything before it was read.
    pub damaged: Option<String>,
}

/// Reads `path` (a bag folder or an .mcap file) once.
pub fn inspect(path: &Path) -> Result<Inspection, crate::InputError> {
    let file = mcap_file(path)?;
    let mut out = Inspection { file: file.clone(), ..Default::default() };
    let mut img = ImageU16::default();
    let result = read_messages(&file, |m| {
        let t = out.topics.entry(m.topic.to_string()).or_insert_with(|| TopicStats {
            schema: m.schema.to_string(),
            encoding: m.encoding.to_string(),
            first_ns: m.log_time_ns,
            ..Default::default()
        });
        t.messages += 1;
        t.bytes += m.data.len() as u64;
        t.first_ns = t.first_ns.min(m.log_time_ns);
        t.last_ns = t.last_ns.max(m.log_time_ns);
        let wire = Wire::of_encoding(m.encoding).unwrap_or_default();
        match m.schema {
            "tf2_msgs/msg/TFMessage" if m.topic == TF_STATIC_TOPIC => match decode::tf_message_in(m.data, wire) {
                Ok(ts) => ts.into_iter().for_each(|(parent, child, tr)| out.tf.insert(parent, child, tr)),
                Err(_) => out.undecodable += 1,
            },
            "sensor_msgs/msg/CameraInfo" => match decode::camera_info_in(m.data, wire) {
                Ok(info) => {
                    out.infos.insert(m.topic.to_string(), (info.width, info.height, info.is_undistorted()));
                }
                Err(_) => out.undecodable += 1,
            },
            "sensor_msgs/msg/Image" | "sensor_msgs/msg/CompressedImage" if !out.images.contains_key(m.topic) => {
                match if m.schema == "sensor_msgs/msg/Image" {
                    decode::image_u16(m.data, &mut img)
                } else {
                    decode::compressed_depth(m.data, &mut img)
                } {
                    Ok(()) => {
                        out.images.insert(
                            m.topic.to_string(),
                            (img.frame_id.clone(), img.encoding.clone(), img.width, img.height),
                        );
                    }
                    Err(_) => out.undecodable += 1,
                }
            }
            _ => {}
        }
    });
    if let Err(e) = result {
        out.damaged = Some(e.0);
    }
    Ok(out)
}

/// A transform as translation (m) and roll, pitch, yaw (degrees).
pub fn describe(t: &Transform) -> String {
    let [x, y, z] = t.translation;
    let q = DQuat::from_xyzw(t.rotation[0], t.rotation[1], t.rotation[2], t.rotation[3]);
    let (yaw, pitch, roll) = q.normalize().to_euler(EulerRot::ZYX);
    format!(
        "xyz ({x:.3}, {y:.3}, {z:.3}) m, rpy ({:.1}, {:.1}, {:.1})°",
        roll.to_degrees(),
        pitch.to_degrees(),
        yaw.to_degrees()
    )
}

/// The report `pedrisk inspect` prints.
pub fn format(ins: &Inspection, topics: &ReplayTopics) -> String {
    let mut s = format!("{}\n\ntopics\n", ins.file.display());
    let width = ins.topics.keys().map(String::len).max().unwrap_or(5).max(5);
    s.push_str(&format!("  {:width$}  {:<30} {:>8} {:>8} {:>10}\n", "topic", "type", "msgs", "Hz", "MB"));
    for (name, t) in &ins.topics {
        let hz = t.rate_hz().map_or_else(|| "-".into(), |r| format!("{r:.1}"));
        let ty = if t.encoding == "cdr" { t.schema.clone() } else { format!("{} ({})", t.schema, t.encoding) };
        // ROS 1 bags say so once, below the table.
        s.push_str(&format!("  {name:width$}  {ty:<30} {:>8} {hz:>8} {:>10.2}\n", t.messages, t.bytes as f64 / 1e6));
    }
    s.push_str("\n/tf_static tree\n");
    if ins.tf.is_empty() {
        s.push_str("  (none)\n");
    }
    for root in ins.tf.roots() {
        s.push_str(&format!("  {root}\n"));
        tree_lines(&ins.tf, &root, 2, &mut s);
    }
    let schemas: BTreeMap<String, String> = ins.topics.iter().map(|(t, v)| (t.clone(), v.schema.clone())).collect();
    let resolved = match topics.resolve(&schemas) {
        Ok(r) => r,
        Err(e) => {
            s.push_str(&format!("\nwhat `pedrisk replay` would use: nothing: {e}\n"));
            return s;
        }
    };
    s.push_str(&format!(
        "\nwhat `pedrisk replay` would use (cameras: {}; base frame {})\n",
        resolved.how, resolved.base_frame
    ));
    for cam in &resolved.cameras {
        let (depth, info) = (&cam.depth, &cam.info);
        s.push_str(&format!("  camera {}\n", cam.name));
        match ins.topics.get(depth) {
            None => s.push_str(&format!("    depth     {depth}: absent (the replay runs without this camera)\n")),
            Some(t) => {
                let first = ins.images.get(depth);
                let shape = first.map_or_else(String::new, |(_, enc, w, h)| format!(", {w} × {h} {enc}"));
                s.push_str(&format!("    depth     {depth}: {} images{shape}\n", t.messages));
                if let Some((frame, ..)) = first {
                    let pose = if ins.tf.is_empty() {
                        "no /tf_static: no pose, the images cannot be used".to_string()
                    } else {
                        match ins.tf.resolve(&resolved.base_frame, frame) {
                            Ok(tr) => describe(&tr),
                            Err(e) => format!("ERROR {e}"),
                        }
                    };
                    s.push_str(&format!("    frame     {frame}: {pose}\n"));
                }
            }
        }
        match ins.infos.get(info) {
            Some((w, h, undistorted)) => s.push_str(&format!(
                "    info      {info}: {w} × {h}{}\n",
                if *undistorted { "" } else { ", distorted (the model is used as pinhole)" }
            )),
            None => s.push_str(&format!("    info      {info}: absent\n")),
        }
    }
    let first_topic = |imu: &ImuTopics| match imu {
        ImuTopics::Combined(t) => t.clone(),
        ImuTopics::Split { gyro, .. } => gyro.clone(),
    };
    match resolved.imu.as_ref().and_then(|(imu, c)| Some((imu, c, ins.topics.get(&first_topic(imu))?))) {
        Some((imu, c, t)) => s.push_str(&format!(
            "  imu        {}: {} samples at {} Hz, in camera {}'s frame\n",
            imu.describe(),
            t.messages,
            t.rate_hz().map_or_else(|| "-".into(), |r| format!("{r:.0}")),
            resolved.cameras[*c].name
        )),
        None => s.push_str("  imu        none found (no attitude or yaw compensation)\n"),
    }
    match ins.topics.get(GROUND_TRUTH_TOPIC) {
        Some(t) => {
            s.push_str(&format!("  truth      {GROUND_TRUTH_TOPIC}: {} frames (the replay is scored)\n", t.messages))
        }
        None => s.push_str("  truth      none (the replay is not scored)\n"),
    }
    if ins.undecodable > 0 {
        s.push_str(&format!("\n{} message(s) did not decode\n", ins.undecodable));
    }
    if let Some(e) = &ins.damaged {
        s.push_str(&format!("\ndamaged: {e} (everything before it is listed)\n"));
    }
    s
}

fn tree_lines(tf: &TfTree, parent: &str, depth: usize, s: &mut String) {
    // A loop in the parents is reported by resolve; here the depth bounds it.
    if depth > 64 {
        return;
    }
    for (child, t) in tf.children(parent) {
        s.push_str(&format!("{}{child}  {}\n", "  ".repeat(depth), describe(t)));
        tree_lines(tf, child, depth + 1, s);
    }
}
