//! A recording's bytes through everything the replay reads them with: the
//! summary, the chunk index for one topic, the linear stream, and the CDR
//! decoder of each message's topic. Seeds: `fuzz/seeds/` (small rosbag2
//! MCAP files, zstd and lz4 chunks, made by `pedrisk simulate`).
#![no_main]

use std::io::Cursor;

use libfuzzer_sys::fuzz_target;
use pedrisk_plugins::bag_reader::{BagMessage, read_messages_from, read_summary_from, read_topic_indexed_from};
use pedrisk_plugins::ros2::decode::{self, ImageU16};

fn decode_one(m: &BagMessage<'_>, img: &mut ImageU16) {
    match m.schema {
        "sensor_msgs/msg/Image" => drop(decode::image_u16(m.data, img)),
        "sensor_msgs/msg/CameraInfo" => drop(decode::camera_info(m.data)),
        "sensor_msgs/msg/Imu" => drop(decode::imu(m.data)),
        "tf2_msgs/msg/TFMessage" => drop(decode::tf_message(m.data)),
        _ => drop(decode::ground_truth(m.data)),
    }
}

fuzz_target!(|data: &[u8]| {
    let mut img = ImageU16::default();
    if let Ok(Some(summary)) = read_summary_from("fuzz", Cursor::new(data)) {
        let topic = summary.channels.values().next().map(|c| c.topic.clone()).unwrap_or_default();
        let _ = read_topic_indexed_from("fuzz", Cursor::new(data), &summary, &topic, |m| decode_one(m, &mut img));
    }
    let _ = read_messages_from("fuzz", Cursor::new(data), |m| decode_one(m, &mut img));
});
