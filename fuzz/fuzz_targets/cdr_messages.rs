//! Every CDR decoder the replay uses, on arbitrary bytes: each must return
//! a message or an error, never panic, hang or allocate without bound.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pedrisk_plugins::ros2::decode::{self, ImageU16};

fuzz_target!(|data: &[u8]| {
    let mut img = ImageU16::default();
    let _ = decode::image_u16(data, &mut img);
    if let Ok(info) = decode::camera_info(data)
        && let Ok(tf) = decode::tf_message(data)
        && let Some((_, _, pose)) = tf.first()
    {
        let _ = decode::camera_model(&info, pose);
    }
    let _ = decode::imu(data);
    let _ = decode::tf_message(data);
    let _ = decode::ground_truth(data);
});
