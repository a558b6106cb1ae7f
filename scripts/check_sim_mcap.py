#!/usr/bin/env python3
"""Reads a `pedrisk simulate` bag with independent tools (the `mcap` and
`mcap-ros2-support` packages, and rosbags' rosbag2 reader) and checks it: topics and schemas, message
counts and rates (depth at 15 Hz, IMU at 200 Hz), that every depth image
and instance mask decodes to the camera's size, the IMU at rest reads
gravity, and the ground truth decodes.

    python3 scripts/check_sim_mcap.py BAG_DIR [--frames N]
"""
import argparse
import glob
import os
import sys

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

CAMERAS = ["left", "center", "right"]


def fail(msg):
    print(f"check_sim_mcap: FAIL: {msg}")
    sys.exit(1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("bag")
    ap.add_argument("--frames", type=int, help="expected number of depth frames per camera")
    args = ap.parse_args()
    files = glob.glob(os.path.join(args.bag, "*.mcap"))
    if len(files) != 1 or not os.path.isfile(os.path.join(args.bag, "metadata.yaml")):
        fail(f"{args.bag} is not a rosbag2 folder with one .mcap and metadata.yaml")
    expected = {}
    for c in CAMERAS:
        expected[f"/camera/{c}/depth/image_rect_raw"] = "sensor_msgs/msg/Image"
        expected[f"/camera/{c}/depth/camera_info"] = "sensor_msgs/msg/CameraInfo"
        expected[f"/pedrisk/{c}/instance_mask"] = "sensor_msgs/msg/Image"
    expected["/camera/center/imu"] = "sensor_msgs/msg/Imu"
    expected["/tf_static"] = "tf2_msgs/msg/TFMessage"
    expected["/pedrisk/ground_truth"] = "pedrisk_msgs/msg/GroundTruth"

    times = {t: [] for t in expected}
    checks = 0
    blind = {}
    with open(files[0], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        topics = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
        for t, ty in expected.items():
            if topics.get(t) != ty:
                fail(f"topic {t}: schema {topics.get(t)!r}, expected {ty}")
        for ch in summary.channels.values():
            if ch.message_encoding != "cdr" or summary.schemas[ch.schema_id].encoding != "ros2msg":
                fail(f"{ch.topic}: encodings {ch.message_encoding}/{summary.schemas[ch.schema_id].encoding}")
        accel = []
        for schema, channel, message, msg in reader.iter_decoded_messages():
            topic = channel.topic
            times[topic].append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 if hasattr(msg, "header") else message.log_time * 1e-9)
            if topic.endswith("image_rect_raw") or topic.endswith("instance_mask"):
                enc = "16UC1" if topic.endswith("image_rect_raw") else "mono16"
                if msg.encoding != enc or msg.step != 2 * msg.width:
                    fail(f"{topic}: encoding {msg.encoding}, step {msg.step}")
                img = np.frombuffer(bytes(msg.data), dtype="<u2").reshape(msg.height, msg.width)
                if (msg.width, msg.height) != (480, 848):
                    fail(f"{topic}: {msg.width}x{msg.height}")
                if enc == "16UC1":
                    if img.max() > 10000:
                        fail(f"{topic}: depth {img.max()} mm beyond the rig's 10 m")
                    # A frame can be blind: something nearer than the minimum
                    # range covers the lens (a walker passing through the
                    # wearer), and a D4xx reports that as invalid too.
                    blind[topic] = blind.get(topic, 0) + (np.count_nonzero(img) == 0)
                checks += 1
            elif topic.endswith("camera_info"):
                if msg.k[0] <= 0 or msg.k[8] != 1.0 or len(msg.d) != 5:
                    fail(f"{topic}: bad intrinsics {msg.k}")
            elif topic.endswith("/imu"):
                accel.append([msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z])
                if msg.orientation_covariance[0] != -1.0:
                    fail("IMU orientation_covariance[0] should be -1 (no orientation)")
            elif topic == "/tf_static":
                frames = {tr.child_frame_id for tr in msg.transforms}
                want = {f"{c}_depth_optical_frame" for c in CAMERAS} | {"center_imu_optical_frame"}
                if frames != want:
                    fail(f"tf_static frames {frames}")
            elif topic == "/pedrisk/ground_truth":
                for o in msg.objects:
                    if not all(np.isfinite([o.px, o.py, o.vx, o.vy])):
                        fail("ground truth has a non-finite state")
    n_depth = len(times["/camera/center/depth/image_rect_raw"])
    if args.frames is not None and n_depth != args.frames:
        fail(f"{n_depth} depth frames, expected {args.frames}")
    for t in expected:
        n = len(times[t])
        want = 1 if t == "/tf_static" else n_depth
        if t.endswith("/imu"):
            continue
        if n != want:
            fail(f"{t}: {n} messages, expected {want}")
    for topic, n in blind.items():
        if n > 0.05 * n_depth:
            fail(f"{topic}: {n} of {n_depth} frames have no valid depth")
    rate = lambda ts: (len(ts) - 1) / (ts[-1] - ts[0])
    depth_hz = rate(times["/camera/center/depth/image_rect_raw"])
    imu_hz = rate(times["/camera/center/imu"])
    if abs(depth_hz - 15.0) > 0.05 or abs(imu_hz - 200.0) > 0.5:
        fail(f"rates: depth {depth_hz:.3f} Hz, IMU {imu_hz:.3f} Hz")
    g = np.linalg.norm(np.mean(np.array(accel), axis=0))
    if abs(g - 9.80665) > 0.1:
        fail(f"mean specific force {g:.3f} m/s², expected about g")
    # rosbags' rosbag2 reader (another implementation): the same topics and
    # counts, the offered QoS (/tf_static transient-local, as players need it
    # to latch), and a depth image deserialised by its own typestore.
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    with Reader(args.bag) as r:
        for c in r.connections:
            want = len(times[c.topic])
            if c.msgcount != want:
                fail(f"rosbags: {c.topic} has {c.msgcount} messages, the mcap reader saw {want}")
            qos = c.ext.offered_qos_profiles
            durability = "TRANSIENT_LOCAL" if c.topic == "/tf_static" else "VOLATILE"
            if len(qos) != 1 or qos[0].durability.name != durability or qos[0].reliability.name != "RELIABLE":
                fail(f"rosbags: {c.topic} offered QoS {qos}, expected reliable {durability.lower()}")
        depth = [c for c in r.connections if c.topic == "/camera/left/depth/image_rect_raw"]
        for _, _, raw in r.messages(connections=depth):
            img = ts.deserialize_cdr(raw, "sensor_msgs/msg/Image")
            if img.encoding != "16UC1" or len(img.data) != img.height * img.step:
                fail(f"rosbags: depth image {img.width}x{img.height} {img.encoding} with {len(img.data)} bytes")
            break
    print(
        f"check_sim_mcap: ok (mcap and rosbags readers, QoS checked): {len(topics)} topics, {n_depth} frames at {depth_hz:.2f} Hz, "
        f"{len(times['/camera/center/imu'])} IMU samples at {imu_hz:.1f} Hz, {checks} images decoded, "
        f"{sum(blind.values())} blind depth images, |mean accel| {g:.2f}"
    )


if __name__ == "__main__":
    main()
