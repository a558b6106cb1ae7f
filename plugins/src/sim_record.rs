//! `pedrisk simulate`'s output: a simulated run as a rosbag2 bag folder
//! (`metadata.yaml` and one `.mcap` file) with realsense-ros topic names
//! (BRIEF §10.2), three cameras named after the rig config:
//!
//! | topic | type |
//! |---|---|
//! | `/camera/<name>/depth/image_rect_raw` | sensor_msgs/msg/Image, 16UC1, mm, 0 = invalid |
//! | `/camera/<name>/depth/camera_info` | sensor_msgs/msg/CameraInfo |
//! | `/camera/<imu camera>/imu` | sensor_msgs/msg/Imu, gyro and accel at 200 Hz (unite_imu_method) |
//! | `/tf_static` | tf2_msgs/msg/TFMessage: `base_link` → each `<name>_depth_optical_frame` and the IMU frame |
//! | `/pedrisk/ground_truth` | pedrisk_msgs/msg/GroundTruth: wearer pose, gait, objects in the ego frame |
//! | `/pedrisk/<name>/instance_mask` | sensor_msgs/msg/Image, mono16 instance labels |
//!
//! `base_link` is the ego frame. The IMU frame is taken to coincide with
//! its camera's depth optical frame. Times start at 0 s. The ground truth
//! is written after the sensor data, in chunks of its own (log times are
//! still the frames' stamps): a replay, which needs the whole series before
//! the first frame to know the ideal warnings, reads it through the chunk
//! index without decompressing every image twice.
//!
//! Beside the bag, the same ground truth as CSV: `truth.csv`
//! (`t_s,id,px_m,py_m`, the columns every run writes) and `poses.csv`, the
//! wearer's true pose per frame: the ego frame in the world (`x_m, y_m,
//! heading_rad`) and the vest in the ego frame (translation and quaternion).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions, Writer};
use pedrisk_scenes::sim::{InstanceClass, SimFrame, Simulator, affine_pose};

use crate::ros2::cdr::CdrWriter;
use crate::ros2::msgs::{self, GtObject, Transform};

pub const GROUND_TRUTH_TOPIC: &str = "/pedrisk/ground_truth";
pub const POSES_HEADER: &str = "t_s,x_m,y_m,heading_rad,vest_x_m,vest_y_m,vest_z_m,vest_qx,vest_qy,vest_qz,vest_qw";
pub const TF_STATIC_TOPIC: &str = "/tf_static";

pub fn depth_topic(camera: &str) -> String {
    format!("/camera/{camera}/depth/image_rect_raw")
}
pub fn camera_info_topic(camera: &str) -> String {
    format!("/camera/{camera}/depth/camera_info")
}
pub fn imu_topic(camera: &str) -> String {
    format!("/camera/{camera}/imu")
}
pub fn mask_topic(camera: &str) -> String {
    format!("/pedrisk/{camera}/instance_mask")
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChunkCompression {
    Zstd,
    Lz4,
    None,
}

#[derive(Clone, Copy, Debug)]
pub struct RecordOptions {
    pub compression: ChunkCompression,
    pub masks: bool,
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self { compression: ChunkCompression::Zstd, masks: true }
    }
}

/// What was written.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Recording {
    pub mcap: PathBuf,
    pub frames: usize,
    pub imu_samples: usize,
    pub messages: BTreeMap<String, u64>,
    pub duration_ns: u64,
}

use crate::ros2::decode::stamp_ns as t_ns;

fn tf(p: &pedrisk_scenes::sim::body::Pose) -> Transform {
    Transform::from_pose(p)
}

struct Channels {
    depth: Vec<u16>,
    info: Vec<u16>,
    mask: Vec<u16>,
    imu: u16,
    tf: u16,
    gt: u16,
}

/// Renders every frame of `sim` and writes the bag folder `dir`. Each file
/// is written to a temporary and renamed into place when whole
/// (`pedrisk_output`), the MCAP last: an error or an interrupt leaves no
/// partial recording.
pub fn record(sim: &mut Simulator, dir: &Path, opts: RecordOptions) -> Result<Recording, crate::OutputError> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: create: {e}", dir.display()))?;
    let name = dir.file_name().map_or_else(|| "bag".to_string(), |n| n.to_string_lossy().into_owned());
    let mcap_path = dir.join(format!("{name}_0.mcap"));
    pedrisk_output::write_via(&mcap_path, |tmp| record_into(sim, dir, &mcap_path, tmp, opts))
}

#[allow(clippy::expect_used, reason = "invariants: channel registered above")]
fn record_into(
    sim: &mut Simulator,
    dir: &Path,
    mcap_path: &Path,
    tmp: &Path,
    opts: RecordOptions,
) -> Result<Recording, crate::OutputError> {
    let io = |what: &str, e: &dyn std::fmt::Display| format!("{}: {what}: {e}", dir.display());
    let file = File::create(tmp).map_err(|e| io("create mcap", &e))?;
    let compression = match opts.compression {
        ChunkCompression::Zstd => Some(Compression::Zstd),
        ChunkCompression::Lz4 => Some(Compression::Lz4),
        ChunkCompression::None => None,
    };
    let mut out =
        Writer::with_options(BufWriter::new(file), WriteOptions::new().compression(compression).profile("ros2"))
            .map_err(|e| io("mcap", &e))?;
    let m = |e: mcap::McapError| format!("{}: mcap: {e}", mcap_path.display());

    let cams: Vec<String> = sim.config.rig.cameras.iter().map(|c| c.name.clone()).collect();
    let imu_cam = sim.config.rig.cameras.iter().find(|c| c.imu).map(|c| c.name.clone()).unwrap_or_default();
    let image_schema =
        out.add_schema("sensor_msgs/msg/Image", "ros2msg", msgs::image_schema().as_bytes()).map_err(m)?;
    let info_schema =
        out.add_schema("sensor_msgs/msg/CameraInfo", "ros2msg", msgs::camera_info_schema().as_bytes()).map_err(m)?;
    let imu_schema = out.add_schema("sensor_msgs/msg/Imu", "ros2msg", msgs::imu_schema().as_bytes()).map_err(m)?;
    let tf_schema =
        out.add_schema("tf2_msgs/msg/TFMessage", "ros2msg", msgs::tf_message_schema().as_bytes()).map_err(m)?;
    let gt_schema =
        out.add_schema("pedrisk_msgs/msg/GroundTruth", "ros2msg", msgs::ground_truth_schema().as_bytes()).map_err(m)?;
    // The QoS each topic is offered with, as `ros2 bag record` stores it
    // (rosbag2 ≥ 9: YAML with enum names): sensors volatile, /tf_static
    // transient-local (latched), which is how players republish it.
    let sensor_qos = BTreeMap::from([("offered_qos_profiles".to_string(), qos_yaml(false, ""))]);
    let latched_qos = BTreeMap::from([("offered_qos_profiles".to_string(), qos_yaml(true, ""))]);
    let mut channel = |schema: u16, topic: &str| {
        let meta = if topic == TF_STATIC_TOPIC { &latched_qos } else { &sensor_qos };
        out.add_channel(schema, topic, "cdr", meta)
    };
    let ch = Channels {
        depth: cams.iter().map(|c| channel(image_schema, &depth_topic(c))).collect::<Result<_, _>>().map_err(m)?,
        info: cams.iter().map(|c| channel(info_schema, &camera_info_topic(c))).collect::<Result<_, _>>().map_err(m)?,
        mask: if opts.masks {
            cams.iter().map(|c| channel(image_schema, &mask_topic(c))).collect::<Result<_, _>>().map_err(m)?
        } else {
            Vec::new()
        },
        imu: channel(imu_schema, &imu_topic(&imu_cam)).map_err(m)?,
        tf: channel(tf_schema, TF_STATIC_TOPIC).map_err(m)?,
        gt: channel(gt_schema, GROUND_TRUTH_TOPIC).map_err(m)?,
    };
    let mut topics: BTreeMap<u16, (String, String, u64)> = BTreeMap::new();
    for (i, c) in cams.iter().enumerate() {
        topics.insert(ch.depth[i], (depth_topic(c), "sensor_msgs/msg/Image".into(), 0));
        topics.insert(ch.info[i], (camera_info_topic(c), "sensor_msgs/msg/CameraInfo".into(), 0));
        if opts.masks {
            topics.insert(ch.mask[i], (mask_topic(c), "sensor_msgs/msg/Image".into(), 0));
        }
    }
    topics.insert(ch.imu, (imu_topic(&imu_cam), "sensor_msgs/msg/Imu".into(), 0));
    topics.insert(ch.tf, (TF_STATIC_TOPIC.into(), "tf2_msgs/msg/TFMessage".into(), 0));
    topics.insert(ch.gt, (GROUND_TRUTH_TOPIC.into(), "pedrisk_msgs/msg/GroundTruth".into(), 0));

    let mut w = CdrWriter::default();
    let mut write = |out: &mut Writer<BufWriter<File>>, channel: u16, t: u64, data: &[u8]| -> Result<(), String> {
        let entry = topics.get_mut(&channel).expect("channel registered above");
        entry.2 += 1;
        out.write_to_known_channel(
            &MessageHeader { channel_id: channel, sequence: entry.2 as u32, log_time: t, publish_time: t },
            data,
        )
        .map_err(|e| format!("{}: mcap: {e}", mcap_path.display()))
    };

    // Static transforms once, at the start.
    let mut statics: Vec<(String, String, Transform)> = cams
        .iter()
        .zip(sim.ego_from_camera())
        .map(|(c, e)| ("base_link".to_string(), format!("{c}_depth_optical_frame"), tf(&affine_pose(e))))
        .collect();
    if let Some(i) = cams.iter().position(|c| *c == imu_cam) {
        statics.push((
            "base_link".into(),
            format!("{imu_cam}_imu_optical_frame"),
            tf(&affine_pose(&sim.ego_from_camera()[i])),
        ));
    }
    msgs::tf_message(&mut w, 0, &statics);
    write(&mut out, ch.tf, 0, &w.buf)?;

    let k = sim.config.rig.intrinsics();
    let label_of: BTreeMap<u32, (u16, u8)> = sim
        .instances
        .iter()
        .map(|i| {
            let kind = match i.class {
                InstanceClass::Object => 0,
                InstanceClass::Obstacle => 1,
                InstanceClass::Hole => 2,
            };
            (i.scene_id, (i.label, kind))
        })
        .collect();
    let csv_err = |e: std::io::Error| io("csv", &e);
    let mut truth_csv = pedrisk_output::AtomicFile::create(&dir.join("truth.csv"))?;
    let mut poses_csv = pedrisk_output::AtomicFile::create(&dir.join("poses.csv"))?;
    writeln!(truth_csv, "{}", crate::run_files::TRUTH_HEADER).map_err(csv_err)?;
    writeln!(poses_csv, "{POSES_HEADER}").map_err(csv_err)?;
    let mut frame = SimFrame::default();
    let mut imu_samples = 0;
    let mut objects = Vec::new();
    let mut ground_truth: Vec<(u64, Vec<u8>)> = Vec::new();
    let n = sim.frames();
    for f in 0..n {
        sim.render_frame(f, &mut frame);
        let t = t_ns(frame.t_s);
        for (i, c) in cams.iter().enumerate() {
            let optical = format!("{c}_depth_optical_frame");
            msgs::image_u16(&mut w, t, &optical, k.width, k.height, "16UC1", &frame.depth[i]);
            write(&mut out, ch.depth[i], t, &w.buf)?;
            msgs::camera_info(
                &mut w,
                t,
                &optical,
                k.width,
                k.height,
                k.fx as f64,
                k.fy as f64,
                k.cx as f64,
                k.cy as f64,
            );
            write(&mut out, ch.info[i], t, &w.buf)?;
            if opts.masks {
                msgs::image_u16(&mut w, t, &optical, k.width, k.height, "mono16", &frame.labels[i]);
                write(&mut out, ch.mask[i], t, &w.buf)?;
            }
        }
        objects.clear();
        objects.extend(sim.episode.frames[f].objects.iter().map(|o| {
            let (label, kind) = label_of.get(&o.id).copied().unwrap_or((0, 0));
            // 3: static structure (a wall, a long kerb), scored as structure.
            let kind = if o.structure.is_some() { 3 } else { kind };
            GtObject { id: o.id, label, kind, p: o.p.to_array(), v: o.v.to_array() }
        }));
        let user = &sim.episode.user[f];
        let ego = sim.body().ego_from_vest(frame.t_s);
        msgs::ground_truth(&mut w, t, [user.p.x, user.p.y, user.heading], &tf(&ego), &objects);
        for o in &sim.episode.frames[f].objects {
            writeln!(truth_csv, "{},{},{},{}", frame.t_s, o.id, o.p.x, o.p.y).map_err(csv_err)?;
        }
        let (et, er) = (ego.trans, ego.rot);
        writeln!(
            poses_csv,
            "{},{},{},{},{},{},{},{},{},{},{}",
            frame.t_s, user.p.x, user.p.y, user.heading, et.x, et.y, et.z, er.x, er.y, er.z, er.w
        )
        .map_err(csv_err)?;
        ground_truth.push((t, w.buf.clone()));
        let imu_frame = format!("{imu_cam}_imu_optical_frame");
        for s in &frame.imu {
            let ts = t_ns(s.t_s);
            msgs::imu(&mut w, ts, &imu_frame, s.gyro.to_array(), s.accel.to_array());
            write(&mut out, ch.imu, ts, &w.buf)?;
        }
        imu_samples += frame.imu.len();
    }
    // The ground truth goes last, in chunks of its own, so that a replay
    // reads it through the chunk index without decompressing the images.
    out.flush().map_err(m)?;
    for (t, data) in &ground_truth {
        write(&mut out, ch.gt, *t, data)?;
    }
    out.finish().map_err(m)?;
    truth_csv.commit()?;
    poses_csv.commit()?;
    let duration_ns = t_ns(sim.episode.frames.last().map_or(0.0, |f| f.t_s));
    let rec = Recording {
        mcap: mcap_path.to_path_buf(),
        frames: n,
        imu_samples,
        messages: topics.values().map(|(t, _, c)| (t.clone(), *c)).collect(),
        duration_ns,
    };
    let meta = metadata_yaml(&rec, &topics.into_values().collect::<Vec<_>>());
    pedrisk_output::write_atomic(&dir.join("metadata.yaml"), meta.as_bytes())?;
    Ok(rec)
}

/// One offered QoS profile as rosbag2 (version 9) writes it, each line
/// prefixed by `indent`: reliable, keep-last, volatile, or transient-local
/// for latched topics; infinite deadline, lifespan and lease.
pub fn qos_yaml(latched: bool, indent: &str) -> String {
    let (depth, durability) = if latched { (1, "transient_local") } else { (10, "volatile") };
    let never = "\n    sec: 9223372036\n    nsec: 854775807";
    let lines = format!(
        "- history: keep_last\n  depth: {depth}\n  reliability: reliable\n  durability: {durability}\n  deadline:{never}\n  lifespan:{never}\n  liveliness: automatic\n  liveliness_lease_duration:{never}\n  avoid_ros_namespace_conventions: false\n"
    );
    lines.lines().map(|l| format!("{indent}{l}\n")).collect()
}

/// rosbag2's `metadata.yaml` (version 9) for one MCAP file.
fn metadata_yaml(rec: &Recording, topics: &[(String, String, u64)]) -> String {
    let file = rec.mcap.file_name().map_or_else(String::new, |f| f.to_string_lossy().into_owned());
    let total: u64 = topics.iter().map(|t| t.2).sum();
    let mut y = format!(
        "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n  duration:\n    nanoseconds: {}\n  starting_time:\n    nanoseconds_since_epoch: 0\n  message_count: {total}\n  topics_with_message_count:\n",
        rec.duration_ns
    );
    for (name, ty, count) in topics {
        y.push_str(&format!(
            "    - topic_metadata:\n        name: {name}\n        type: {ty}\n        serialization_format: cdr\n        offered_qos_profiles:\n{}        type_description_hash: \"\"\n      message_count: {count}\n",
            qos_yaml(name == TF_STATIC_TOPIC, "          ")
        ));
    }
    y.push_str(&format!(
        "  compression_format: \"\"\n  compression_mode: \"\"\n  relative_file_paths:\n    - {file}\n  files:\n    - path: {file}\n      starting_time:\n        nanoseconds_since_epoch: 0\n      duration:\n        nanoseconds: {}\n      message_count: {total}\n  custom_data: ~\n  ros_distro: jazzy\n",
        rec.duration_ns
    ));
    y
}
