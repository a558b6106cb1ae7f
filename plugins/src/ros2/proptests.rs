//! Property tests of the CDR readers (the reliability issue's hostile-input
//! suite): what the writers produce reads back exactly, and no byte string,
//! truncation or flip of a valid message makes a decoder panic or allocate
//! beyond its input.
#![allow(clippy::unwrap_used, reason = "tests fail loudly")]

use proptest::prelude::*;

use super::cdr::CdrWriter;
use super::decode::{self, ImageU16};
use super::msgs::{self, Transform};

/// Stamps a ROS time can hold (int32 seconds).
fn stamp() -> impl Strategy<Value = u64> {
    (0u64..(i32::MAX as u64)).prop_flat_map(|s| (Just(s), 0u64..1_000_000_000)).prop_map(|(s, n)| s * 1_000_000_000 + n)
}

fn frame_id() -> impl Strategy<Value = String> {
    "[a-z_/0-9]{0,24}"
}

/// A 16UC1 image of up to 24 × 24 pixels.
fn image() -> impl Strategy<Value = (u64, String, u32, u32, Vec<u16>)> {
    (stamp(), frame_id(), 1u32..24, 1u32..24).prop_flat_map(|(t, f, w, h)| {
        (Just(t), Just(f), Just(w), Just(h), proptest::collection::vec(any::<u16>(), (w * h) as usize))
    })
}

/// A sensor_msgs/CompressedImage with `format` and `data`.
fn compressed(t: u64, f: &str, format: &str, data: &[u8]) -> Vec<u8> {
    let mut cdr = CdrWriter::default();
    cdr.begin();
    msgs::header(&mut cdr, t, f);
    cdr.string(format);
    cdr.bytes(data);
    cdr.buf
}

/// A 16-bit greyscale PNG, by the png crate's encoder.
fn png16(w: u32, h: u32, data: &[u16]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, w, h);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Sixteen);
    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_be_bytes()).collect();
    enc.write_header().unwrap().write_image_data(&bytes).unwrap();
    out
}

#[test]
fn compressed_depth_headers_and_sizes() {
    let png = png16(3, 2, &[0, 1, 2, 1000, 65535, 7]);
    let mut img = ImageU16::default();
    let mut with_header = vec![0u8; 12];
    with_header.extend_from_slice(&png);
    decode::compressed_depth(&compressed(5, "cam", "16UC1; compressedDepth png", &with_header), &mut img).unwrap();
    assert_eq!((img.width, img.height, img.t_ns, img.frame_id.as_str()), (3, 2, 5, "cam"));
    assert_eq!(img.data, [0, 1, 2, 1000, 65535, 7]);
    decode::compressed_depth(&compressed(5, "cam", "16UC1; png", &png), &mut img).unwrap();
    assert_eq!(img.data, [0, 1, 2, 1000, 65535, 7]);
    for (format, data) in [
        ("32FC1; compressedDepth", &with_header[..]),
        ("16UC1; compressedDepth", &with_header[..8]),
        ("jpeg", &png[..]),
        ("16UC1; png", &png[..png.len() / 2]),
    ] {
        assert!(decode::compressed_depth(&compressed(0, "", format, data), &mut img).is_err(), "{format}");
    }
    // A header claiming 100 000 × 100 000 pixels is refused before anything is allocated.
    let mut huge = png.clone();
    huge[16..20].copy_from_slice(&100_000u32.to_be_bytes());
    huge[20..24].copy_from_slice(&100_000u32.to_be_bytes());
    assert!(decode::compressed_depth(&compressed(0, "", "16UC1; png", &huge), &mut img).is_err());
}

fn finite() -> impl Strategy<Value = f64> {
    -1e6f64..1e6
}

fn encoded_image(t: u64, f: &str, w: u32, h: u32, data: &[u16]) -> Vec<u8> {
    let mut cdr = CdrWriter::default();
    msgs::image_u16(&mut cdr, t, f, w, h, "16UC1", data);
    cdr.buf
}

/// Every decoder on `bytes`: each returns, whatever the bytes.
fn decode_all(bytes: &[u8]) {
    let mut img = ImageU16::default();
    if decode::image_u16(bytes, &mut img).is_ok() {
        // What was accepted fits the message it came from.
        assert!(img.data.len() * 2 <= bytes.len());
    }
    let _ = decode::compressed_depth(bytes, &mut img);
    let _ = decode::camera_info(bytes);
    let _ = decode::imu(bytes);
    if let Ok(tf) = decode::tf_message(bytes) {
        assert!(tf.len() <= bytes.len() / 64 + 1);
    }
    let _ = decode::ground_truth(bytes);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn images_read_back_exactly((t, f, w, h, data) in image()) {
        let bytes = encoded_image(t, &f, w, h, &data);
        let mut img = ImageU16::default();
        decode::image_u16(&bytes, &mut img).unwrap();
        prop_assert_eq!(img.t_ns, t);
        prop_assert_eq!(&img.frame_id, &f);
        prop_assert_eq!((img.width, img.height), (w, h));
        prop_assert_eq!(&img.data, &data);
    }

    #[test]
    fn a_truncated_or_flipped_image_is_an_error_or_a_fitting_image(
        (t, f, w, h, data) in image(),
        cut in any::<prop::sample::Index>(),
        flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..4),
    ) {
        let mut bytes = encoded_image(t, &f, w, h, &data);
        for (i, b) in &flips {
            let k = i.index(bytes.len());
            bytes[k] ^= b;
        }
        let cut = cut.index(bytes.len());
        decode_all(&bytes[..cut]);
        decode_all(&bytes);
        // A cut inside the pixel data is always refused.
        let mut img = ImageU16::default();
        let whole = encoded_image(t, &f, w, h, &data);
        prop_assert!(decode::image_u16(&whole[..whole.len() - 1], &mut img).is_err());
    }

    #[test]
    fn imu_and_tf_read_back_exactly(
        t in stamp(),
        gyro in proptest::array::uniform3(finite()),
        accel in proptest::array::uniform3(finite()),
        transforms in proptest::collection::vec((frame_id(), frame_id(), proptest::array::uniform3(finite()), proptest::array::uniform4(-1.0f64..1.0)), 0..6),
    ) {
        let mut cdr = CdrWriter::default();
        msgs::imu(&mut cdr, t, "imu", gyro, accel);
        let imu = decode::imu(&cdr.buf).unwrap();
        prop_assert_eq!((imu.t_ns, imu.gyro, imu.accel), (t, gyro, accel));
        let tf: Vec<(String, String, Transform)> = transforms
            .iter()
            .map(|(p, c, tr, r)| (p.clone(), c.clone(), Transform { translation: *tr, rotation: *r }))
            .collect();
        msgs::tf_message(&mut cdr, t, &tf);
        let back = decode::tf_message(&cdr.buf).unwrap();
        prop_assert_eq!(back.len(), tf.len());
        for ((p, c, tr), (p2, c2, tr2)) in back.iter().zip(&tf) {
            prop_assert_eq!((p, c), (p2, c2));
            prop_assert_eq!(tr.translation, tr2.translation);
            prop_assert_eq!(tr.rotation, tr2.rotation);
        }
        for cut in 0..cdr.buf.len() {
            decode_all(&cdr.buf[..cut]);
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2048)) {
        decode_all(&bytes);
    }
}
