//! Decoding of the ROS 2 messages a recording carries (realsense-ros's
//! depth images, camera infos, IMU; tf_static; pedrisk's ground truth),
//! the inverse of `msgs.rs`. Every length is checked against the buffer
//! (`CdrReader`), so a truncated or hostile message is an error.

use glam::{DQuat, DVec3};
use pedrisk_components::perception::DepthCameraModel;
use pedrisk_scenes::sim::body::Pose;
use pedrisk_scenes::sim::pose_affine;

use super::cdr::{CdrError, CdrReader, Wire};
use super::msgs::{GtObject, Transform};

/// A time in s as a stamp in ns, as recordings carry it.
pub fn stamp_ns(t_s: f64) -> u64 {
    (t_s * 1e9).round().max(0.0) as u64
}

/// Why a message could not be used.
#[derive(Debug, Clone, PartialEq)]
pub enum DecodeError {
    Cdr(CdrError),
    /// Decoded, but not something pedrisk can use (wrong encoding, sizes).
    Unsupported(String),
}

impl From<CdrError> for DecodeError {
    fn from(e: CdrError) -> Self {
        DecodeError::Cdr(e)
    }
}

impl std::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DecodeError::Cdr(e) => write!(f, "{e}"),
            DecodeError::Unsupported(s) => f.write_str(s),
        }
    }
}

fn header(r: &mut CdrReader<'_>) -> Result<(u64, String), DecodeError> {
    // ROS 1's std_msgs/Header starts with a sequence number.
    if r.wire() == Wire::Ros1 {
        let _seq = r.u32()?;
    }
    let sec = r.i32()?;
    let nsec = r.u32()?;
    let frame = r.string()?.to_string();
    // Negative stamps clamp to 0 rather than wrap.
    let t = (sec.max(0) as u64) * 1_000_000_000 + nsec.min(999_999_999) as u64;
    Ok((t, frame))
}

/// Seconds of a stamp in ns, the one conversion every source uses.
pub fn stamp_s(t_ns: u64) -> f64 {
    t_ns as f64 * 1e-9
}

/// The perception camera model of a CameraInfo at a tf pose (16-bit depth
/// in mm). The simulator's source builds its models through this too, so a
/// replay and a direct run see the same numbers.
pub fn camera_model(info: &CameraInfo, pose: &Transform) -> DepthCameraModel {
    let [x, y, z, w] = pose.rotation;
    let p = Pose { rot: DQuat::from_xyzw(x, y, z, w), trans: DVec3::from_array(pose.translation) };
    DepthCameraModel {
        intrinsics: pedrisk_components::perception::Intrinsics {
            width: info.width,
            height: info.height,
            fx: info.k[0] as f32,
            fy: info.k[4] as f32,
            cx: info.k[2] as f32,
            cy: info.k[5] as f32,
        },
        depth_scale: 0.001,
        ego_from_camera: pose_affine(&p),
    }
}

/// A 16-bit single-channel image (`16UC1` depth in mm, or `mono16`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImageU16 {
    pub t_ns: u64,
    pub frame_id: String,
    pub width: u32,
    pub height: u32,
    pub encoding: String,
    pub data: Vec<u16>,
}

/// Decodes a sensor_msgs/Image into `out` (its buffer reused). Only 16-bit
/// single-channel encodings are accepted; rows may be padded (`step`).
pub fn image_u16(buf: &[u8], out: &mut ImageU16) -> Result<(), DecodeError> {
    image_u16_in(buf, Wire::Cdr, out)
}

/// [`image_u16`] in either serialisation (ROS 1 bags: [`Wire::Ros1`]).
pub fn image_u16_in(buf: &[u8], wire: Wire, out: &mut ImageU16) -> Result<(), DecodeError> {
    let mut r = CdrReader::with_wire(buf, wire)?;
    let (t, frame) = header(&mut r)?;
    let height = r.u32()?;
    let width = r.u32()?;
    let encoding = r.string()?;
    if !matches!(encoding, "16UC1" | "mono16" | "16SC1") {
        return Err(DecodeError::Unsupported(format!("image encoding {encoding:?}, expected 16UC1 or mono16")));
    }
    let big_endian = r.u8()? != 0;
    let step = r.u32()? as usize;
    let data = r.bytes()?;
    let (w, h) = (width as usize, height as usize);
    // An empty image is refused too: with no bytes per row, a height of 4 × 10⁹
    // rows fits any message and would be looped over (found by fuzzing).
    if w == 0 || h == 0 || step < w * 2 || data.len() < step.saturating_mul(h) || w.checked_mul(h).is_none() {
        return Err(DecodeError::Unsupported(format!(
            "image {width}×{height} with step {step} does not fit its {} bytes",
            data.len()
        )));
    }
    out.t_ns = t;
    out.frame_id = frame;
    out.width = width;
    out.height = height;
    out.encoding = encoding.to_string();
    out.data.clear();
    out.data.reserve(w * h);
    // One loop per byte order, over whole rows when they are not padded: a
    // byte-order test per pixel kept this loop scalar, and it was an eighth
    // of a replay's time (perf); without it the compiler vectorises it.
    let (runs, run_bytes) = if step == w * 2 { (1, w * h * 2) } else { (h, w * 2) };
    for run in 0..runs {
        let bytes = &data[run * step..run * step + run_bytes];
        // Arrays of two, not `chunks_exact(2)`: its chunk size is a runtime
        // value inside `extend`, which kept the loop scalar.
        let pixels = bytes.as_chunks::<2>().0.iter();
        if big_endian {
            out.data.extend(pixels.map(|&b| u16::from_be_bytes(b)));
        } else {
            out.data.extend(pixels.map(|&b| u16::from_le_bytes(b)));
        }
    }
    Ok(())
}

/// Largest compressed depth image decoded, in pixels: a PNG header can
/// claim any size, and the decoder would allocate it.
pub const MAX_COMPRESSED_PIXELS: u64 = 4096 * 4096;

/// Decodes a sensor_msgs/CompressedImage of 16-bit depth into `out`: image
/// transport's `compressedDepth` (format "16UC1; compressedDepth [png]": a
/// 12-byte header, the compression format and two quantisation floats,
/// then a PNG of the 16-bit depth) or a plain 16-bit greyscale PNG (format
/// "…; png"). The 32FC1 form (quantised inverse depth) is refused.
pub fn compressed_depth(buf: &[u8], out: &mut ImageU16) -> Result<(), DecodeError> {
    compressed_depth_in(buf, Wire::Cdr, out)
}

/// [`compressed_depth`] in either serialisation (ROS 1 bags: [`Wire::Ros1`]).
pub fn compressed_depth_in(buf: &[u8], wire: Wire, out: &mut ImageU16) -> Result<(), DecodeError> {
    let mut r = CdrReader::with_wire(buf, wire)?;
    let (t, frame) = header(&mut r)?;
    let format = r.string()?;
    let data = r.bytes()?;
    let png_bytes = if format.contains("compressedDepth") {
        if !format.starts_with("16UC1") && !format.starts_with("mono16") {
            return Err(DecodeError::Unsupported(format!(
                "compressedDepth format {format:?}: only 16UC1 depth is read (32FC1 is quantised inverse depth)"
            )));
        }
        data.get(12..)
            .ok_or_else(|| DecodeError::Unsupported("compressedDepth shorter than its 12-byte header".into()))?
    } else if format.contains("png") {
        data
    } else {
        return Err(DecodeError::Unsupported(format!(
            "compressed image format {format:?}: expected compressedDepth or png"
        )));
    };
    let bad = |e: &dyn std::fmt::Display| DecodeError::Unsupported(format!("compressed depth: {e}"));
    let mut decoder = png::Decoder::new(std::io::Cursor::new(png_bytes));
    decoder.set_limits(png::Limits { bytes: (MAX_COMPRESSED_PIXELS * 2) as usize });
    let mut reader = decoder.read_info().map_err(|e| bad(&e))?;
    let info = reader.info();
    if info.color_type != png::ColorType::Grayscale || info.bit_depth != png::BitDepth::Sixteen {
        return Err(bad(&format!("expected a 16-bit greyscale PNG, found {:?} {:?}", info.color_type, info.bit_depth)));
    }
    let (width, height) = (info.width, info.height);
    if u64::from(width) * u64::from(height) > MAX_COMPRESSED_PIXELS {
        return Err(bad(&format!("{width}×{height} is larger than {MAX_COMPRESSED_PIXELS} pixels")));
    }
    let mut bytes = vec![0u8; reader.output_buffer_size().ok_or_else(|| bad(&"image too large"))?];
    reader.next_frame(&mut bytes).map_err(|e| bad(&e))?;
    out.t_ns = t;
    out.frame_id = frame;
    out.width = width;
    out.height = height;
    out.encoding = "16UC1".to_string();
    out.data.clear();
    // PNG stores 16-bit samples big-endian.
    out.data
        .extend(bytes.as_chunks::<2>().0.iter().take(width as usize * height as usize).map(|&b| u16::from_be_bytes(b)));
    Ok(())
}

/// sensor_msgs/CameraInfo: size, distortion model and coefficients, K.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CameraInfo {
    pub t_ns: u64,
    pub frame_id: String,
    pub width: u32,
    pub height: u32,
    pub distortion_model: String,
    pub d: Vec<f64>,
    pub k: [f64; 9],
}

impl CameraInfo {
    /// Whether deprojection without undistortion is exact: no coefficients,
    /// or all zero (D4xx depth streams report zero plumb_bob or
    /// Brown-Conrady coefficients).
    pub fn is_undistorted(&self) -> bool {
        self.d.iter().all(|c| *c == 0.0)
    }
}

pub fn camera_info(buf: &[u8]) -> Result<CameraInfo, DecodeError> {
    camera_info_in(buf, Wire::Cdr)
}

/// [`camera_info`] in either serialisation (ROS 1 bags: [`Wire::Ros1`]).
pub fn camera_info_in(buf: &[u8], wire: Wire) -> Result<CameraInfo, DecodeError> {
    let mut r = CdrReader::with_wire(buf, wire)?;
    let (t, frame) = header(&mut r)?;
    let height = r.u32()?;
    let width = r.u32()?;
    let distortion_model = r.string()?.to_string();
    let d = r.f64_seq()?;
    let k = r.f64_array::<9>()?;
    // R, P, binning and ROI follow; pedrisk does not use them.
    Ok(CameraInfo { t_ns: t, frame_id: frame, width, height, distortion_model, d, k })
}

/// sensor_msgs/Imu: angular velocity (rad/s) and linear acceleration (m/s²).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Imu {
    pub t_ns: u64,
    pub gyro: [f64; 3],
    pub accel: [f64; 3],
}

pub fn imu(buf: &[u8]) -> Result<Imu, DecodeError> {
    imu_in(buf, Wire::Cdr)
}

/// [`imu`] in either serialisation (ROS 1 bags: [`Wire::Ros1`]).
pub fn imu_in(buf: &[u8], wire: Wire) -> Result<Imu, DecodeError> {
    let mut r = CdrReader::with_wire(buf, wire)?;
    let (t, _) = header(&mut r)?;
    let _orientation = r.f64_array::<4>()?;
    let _cov = r.f64_array::<9>()?;
    let gyro = r.f64_array::<3>()?;
    let _cov = r.f64_array::<9>()?;
    let accel = r.f64_array::<3>()?;
    Ok(Imu { t_ns: t, gyro, accel })
}

/// tf2_msgs/TFMessage as (parent, child, transform).
pub fn tf_message(buf: &[u8]) -> Result<Vec<(String, String, Transform)>, DecodeError> {
    tf_message_in(buf, Wire::Cdr)
}

/// [`tf_message`] in either serialisation (ROS 1 bags: [`Wire::Ros1`]).
pub fn tf_message_in(buf: &[u8], wire: Wire) -> Result<Vec<(String, String, Transform)>, DecodeError> {
    let mut r = CdrReader::with_wire(buf, wire)?;
    let n = r.u32()? as usize;
    // Each transform takes at least 64 bytes: a count beyond the buffer is hostile.
    if n > buf.len() / 64 + 1 {
        return Err(DecodeError::Unsupported(format!("{n} transforms in {} bytes", buf.len())));
    }
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let (_, parent) = header(&mut r)?;
        let child = r.string()?.to_string();
        let translation = r.f64_array::<3>()?;
        let rotation = r.f64_array::<4>()?;
        out.push((parent, child, Transform { translation, rotation }));
    }
    Ok(out)
}

/// pedrisk_msgs/GroundTruth: the wearer's pose, ego_from_vest and objects.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GroundTruth {
    pub t_ns: u64,
    pub user: [f64; 3],
    pub ego_from_vest: Option<Transform>,
    pub objects: Vec<GtObject>,
}

pub fn ground_truth(buf: &[u8]) -> Result<GroundTruth, DecodeError> {
    ground_truth_in(buf, Wire::Cdr)
}

/// [`ground_truth`] in either serialisation (ROS 1 bags: [`Wire::Ros1`]).
pub fn ground_truth_in(buf: &[u8], wire: Wire) -> Result<GroundTruth, DecodeError> {
    let mut r = CdrReader::with_wire(buf, wire)?;
    let (t, _) = header(&mut r)?;
    let user = [r.f64()?, r.f64()?, r.f64()?];
    let translation = r.f64_array::<3>()?;
    let rotation = r.f64_array::<4>()?;
    let n = r.u32()? as usize;
    if n > buf.len() / 40 + 1 {
        return Err(DecodeError::Unsupported(format!("{n} objects in {} bytes", buf.len())));
    }
    let mut objects = Vec::with_capacity(n);
    for _ in 0..n {
        let id = r.u32()?;
        let label = r.u16()?;
        let kind = r.u8()?;
        let p = r.f64_array::<2>()?;
        let v = r.f64_array::<2>()?;
        objects.push(GtObject { id, label, kind, p, v });
    }
    Ok(GroundTruth { t_ns: t, user, ego_from_vest: Some(Transform { translation, rotation }), objects })
}

#[cfg(test)]
mod tests {
    use super::super::cdr::CdrWriter;
    use super::super::msgs;
    use super::*;

    #[test]
    fn padded_rows_and_either_byte_order_decode_alike() {
        let depth: Vec<u16> = (0..12).map(|i| i * 1000 + 7).collect();
        let (width, height) = (4u32, 3u32);
        for big_endian in [false, true] {
            for pad in [0usize, 3] {
                let mut w = CdrWriter::default();
                w.begin();
                msgs::header(&mut w, 5, "cam");
                w.u32(height);
                w.u32(width);
                w.string("16UC1");
                w.u8(big_endian as u8);
                let step = width as usize * 2 + pad;
                w.u32(step as u32);
                let mut bytes = Vec::new();
                for row in depth.chunks(width as usize) {
                    for &d in row {
                        bytes.extend_from_slice(&if big_endian { d.to_be_bytes() } else { d.to_le_bytes() });
                    }
                    bytes.extend(std::iter::repeat_n(0xAB, pad));
                }
                w.bytes(&bytes);
                let mut img = ImageU16::default();
                image_u16(&w.buf[..], &mut img).unwrap();
                assert_eq!(img.data, depth, "big endian {big_endian}, {pad} bytes of padding");
            }
        }
    }

    #[test]
    fn every_message_round_trips_through_the_encoders() {
        let mut w = CdrWriter::default();
        let depth: Vec<u16> = (0..12).map(|i| i * 1000).collect();
        msgs::image_u16(&mut w, 1_500_000_123, "cam", 4, 3, "16UC1", &depth);
        let mut img = ImageU16::default();
        image_u16(&w.buf[..], &mut img).unwrap();
        assert_eq!((img.t_ns, img.width, img.height, &img.frame_id[..]), (1_500_000_123, 4, 3, "cam"));
        assert_eq!(img.data, depth);
        msgs::camera_info(&mut w, 7, "cam", 4, 3, 400.0, 401.0, 2.0, 1.5);
        let ci = camera_info(&w.buf[..]).unwrap();
        assert_eq!(ci.k, [400.0, 0.0, 2.0, 0.0, 401.0, 1.5, 0.0, 0.0, 1.0]);
        assert!(ci.is_undistorted() && ci.distortion_model == "plumb_bob");
        msgs::imu(&mut w, 9, "imu", [0.1, 0.2, 0.3], [0.0, 0.0, 9.8]);
        assert_eq!(imu(&w.buf[..]).unwrap(), Imu { t_ns: 9, gyro: [0.1, 0.2, 0.3], accel: [0.0, 0.0, 9.8] });
        let t = Transform { translation: [1.0, 2.0, 3.0], rotation: [0.0, 0.0, 0.0, 1.0] };
        msgs::tf_message(&mut w, 0, &[("base_link".into(), "cam".into(), t)]);
        assert_eq!(tf_message(&w.buf[..]).unwrap(), vec![("base_link".into(), "cam".into(), t)]);
        let o = GtObject { id: 3, label: 5, kind: 1, p: [1.0, -2.0], v: [0.5, 0.0] };
        msgs::ground_truth(&mut w, 11, [1.0, 2.0, 0.3], &t, &[o]);
        let gt = ground_truth(&w.buf[..]).unwrap();
        assert_eq!((gt.t_ns, gt.user, gt.objects), (11, [1.0, 2.0, 0.3], vec![o]));
    }

    #[test]
    fn truncated_wrong_and_hostile_messages_are_errors() {
        let mut w = CdrWriter::default();
        msgs::image_u16(&mut w, 0, "cam", 4, 3, "16UC1", &[7; 12]);
        let bytes = w.buf.clone();
        let mut img = ImageU16::default();
        for cut in 0..bytes.len() {
            assert!(image_u16(&bytes[..cut], &mut img).is_err(), "cut at {cut}");
        }
        msgs::image_u16(&mut w, 0, "cam", 4, 3, "rgb8", &[7; 12]);
        assert!(matches!(image_u16(&w.buf[..], &mut img), Err(DecodeError::Unsupported(_))));
        // A width × height larger than the data.
        msgs::image_u16(&mut w, 0, "cam", 400, 300, "16UC1", &[7; 12]);
        assert!(image_u16(&w.buf[..], &mut img).is_err());
        // A transform count far beyond the buffer.
        let mut hostile = crate::ros2::cdr::CDR_LE.to_vec();
        hostile.extend_from_slice(&u32::MAX.to_le_bytes());
        assert!(tf_message(&hostile).is_err());
        assert!(ground_truth(&hostile).is_err());
        assert!(imu(&hostile).is_err());
        assert!(camera_info(&[]).is_err());
        // Found by the fuzzer: width 0, step 0 and a huge height fit any message.
        let mut w = CdrWriter::default();
        msgs::image_u16(&mut w, 0, "cam", 0, 0, "16UC1", &[]);
        let mut empty = w.buf.clone();
        assert!(image_u16(&empty, &mut img).is_err(), "an empty image");
        let height_at = empty.windows(8).position(|x| x == [0u8; 8]).unwrap();
        empty[height_at..height_at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(image_u16(&empty, &mut img).is_err());
        let seed = std::fs::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../fuzz/seeds/cdr_messages/regression-timeout-empty-image.cdr"
        ))
        .unwrap();
        let _ = image_u16(&seed, &mut img);
    }
}
