//! The ROS 2 messages pedrisk writes, with their `ros2msg` schema text (the
//! message definition followed by its dependencies, as rosbag2 stores them).

use super::cdr::CdrWriter;

const SEP: &str = "\n================================================================================\n";

pub const TIME: &str = "int32 sec\nuint32 nanosec\n";
pub const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
pub const VECTOR3: &str = "float64 x\nfloat64 y\nfloat64 z\n";
pub const QUATERNION: &str = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";

fn schema(main: &str, deps: &[(&str, &str)]) -> String {
    let mut s = main.to_string();
    for (name, text) in deps {
        s.push_str(SEP);
        s.push_str(&format!("MSG: {name}\n"));
        s.push_str(text);
    }
    s
}

pub fn image_schema() -> String {
    schema(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n",
        &[("std_msgs/Header", HEADER), ("builtin_interfaces/Time", TIME)],
    )
}

pub fn camera_info_schema() -> String {
    schema(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n",
        &[
            ("std_msgs/Header", HEADER),
            ("builtin_interfaces/Time", TIME),
            (
                "sensor_msgs/RegionOfInterest",
                "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n",
            ),
        ],
    )
}

pub fn imu_schema() -> String {
    schema(
        "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n",
        &[
            ("std_msgs/Header", HEADER),
            ("builtin_interfaces/Time", TIME),
            ("geometry_msgs/Quaternion", QUATERNION),
            ("geometry_msgs/Vector3", VECTOR3),
        ],
    )
}

pub fn tf_message_schema() -> String {
    schema(
        "geometry_msgs/TransformStamped[] transforms\n",
        &[
            (
                "geometry_msgs/TransformStamped",
                "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
            ),
            ("std_msgs/Header", HEADER),
            ("builtin_interfaces/Time", TIME),
            ("geometry_msgs/Transform", "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n"),
            ("geometry_msgs/Vector3", VECTOR3),
            ("geometry_msgs/Quaternion", QUATERNION),
        ],
    )
}

/// pedrisk's ground truth of one frame.
pub fn ground_truth_schema() -> String {
    schema(
        "# Ground truth of one simulated frame.\nstd_msgs/Header header\n# The wearer in the world frame: position (m) and walking heading (rad).\nfloat64 user_x\nfloat64 user_y\nfloat64 user_heading\n# The vest (torso, with the gait) in the ego frame.\ngeometry_msgs/Transform ego_from_vest\n# Objects in the 2D ego frame.\npedrisk_msgs/GroundTruthObject[] objects\n",
        &[
            ("std_msgs/Header", HEADER),
            ("builtin_interfaces/Time", TIME),
            ("geometry_msgs/Transform", "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n"),
            ("geometry_msgs/Vector3", VECTOR3),
            ("geometry_msgs/Quaternion", QUATERNION),
            (
                "pedrisk_msgs/GroundTruthObject",
                "uint32 id\n# Label in the instance masks.\nuint16 label\n# 0 moving object, 1 static obstacle, 2 hole, 3 static structure (a wall, a long kerb).\nuint8 kind\nfloat64 px\nfloat64 py\nfloat64 vx\nfloat64 vy\n",
            ),
        ],
    )
}

/// Header fields: time in ns and frame id.
pub fn header(w: &mut CdrWriter, t_ns: u64, frame_id: &str) {
    w.i32((t_ns / 1_000_000_000) as i32);
    w.u32((t_ns % 1_000_000_000) as u32);
    w.string(frame_id);
}

/// sensor_msgs/Image with 16-bit single-channel data (`16UC1` depth in mm,
/// or `mono16` labels), little-endian.
pub fn image_u16(w: &mut CdrWriter, t_ns: u64, frame_id: &str, width: u32, height: u32, encoding: &str, data: &[u16]) {
    w.begin();
    header(w, t_ns, frame_id);
    w.u32(height);
    w.u32(width);
    w.string(encoding);
    w.u8(0);
    w.u32(width * 2);
    w.u16_as_bytes(data);
}

/// sensor_msgs/CameraInfo of a rectified pinhole camera.
#[allow(clippy::too_many_arguments)]
pub fn camera_info(
    w: &mut CdrWriter,
    t_ns: u64,
    frame_id: &str,
    width: u32,
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
) {
    w.begin();
    header(w, t_ns, frame_id);
    w.u32(height);
    w.u32(width);
    w.string("plumb_bob");
    w.f64_seq(&[0.0; 5]);
    w.f64_array(&[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]);
    w.f64_array(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    w.f64_array(&[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]);
    w.u32(0);
    w.u32(0);
    for _ in 0..4 {
        w.u32(0);
    }
    w.bool(false);
}

/// sensor_msgs/Imu with no orientation (covariance[0] = −1, as realsense-ros).
pub fn imu(w: &mut CdrWriter, t_ns: u64, frame_id: &str, gyro: [f64; 3], accel: [f64; 3]) {
    w.begin();
    header(w, t_ns, frame_id);
    w.f64_array(&[0.0, 0.0, 0.0, 1.0]);
    let mut cov = [0.0; 9];
    cov[0] = -1.0;
    w.f64_array(&cov);
    w.f64_array(&gyro);
    w.f64_array(&[0.0; 9]);
    w.f64_array(&accel);
    w.f64_array(&[0.0; 9]);
}

/// A transform: translation and rotation quaternion (x, y, z, w).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    pub translation: [f64; 3],
    pub rotation: [f64; 4],
}

impl Transform {
    pub fn from_pose(p: &pedrisk_scenes::sim::body::Pose) -> Self {
        Self { translation: p.trans.to_array(), rotation: [p.rot.x, p.rot.y, p.rot.z, p.rot.w] }
    }
}

pub fn transform(w: &mut CdrWriter, t: &Transform) {
    w.f64_array(&t.translation);
    w.f64_array(&t.rotation);
}

/// tf2_msgs/TFMessage of (parent, child, transform) triples.
pub fn tf_message(w: &mut CdrWriter, t_ns: u64, transforms: &[(String, String, Transform)]) {
    w.begin();
    w.u32(transforms.len() as u32);
    for (parent, child, t) in transforms {
        header(w, t_ns, parent);
        w.string(child);
        transform(w, t);
    }
}

/// One object of the ground truth message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GtObject {
    pub id: u32,
    pub label: u16,
    pub kind: u8,
    pub p: [f64; 2],
    pub v: [f64; 2],
}

pub fn ground_truth(w: &mut CdrWriter, t_ns: u64, user: [f64; 3], ego_from_vest: &Transform, objects: &[GtObject]) {
    w.begin();
    header(w, t_ns, "base_link");
    for x in user {
        w.f64(x);
    }
    transform(w, ego_from_vest);
    w.u32(objects.len() as u32);
    for o in objects {
        w.u32(o.id);
        w.u16(o.label);
        w.u8(o.kind);
        w.f64_array(&o.p);
        w.f64_array(&o.v);
    }
}
