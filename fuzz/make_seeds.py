#!/usr/bin/env python3
"""Writes the fuzz seeds: tiny realsense-ros-style rosbag2 MCAP files (two
frames of 8×6 depth images, CameraInfo, IMU, tf_static) with zstd, lz4 and
no chunk compression, and single CDR messages for cdr_messages. Messages are
serialized by `rosbags`, files written by the `mcap` package, so the seeds
come from independent writers.

    python3 fuzz/make_seeds.py   (writes fuzz/seeds/mcap_recording/ and fuzz/seeds/cdr_messages/)
"""
import os

import numpy as np
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_typestore

HERE = os.path.dirname(os.path.abspath(__file__))
W, H = 8, 6


def messages():
    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Vector3, Quaternion = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    ROI = T["sensor_msgs/msg/RegionOfInterest"]

    def header(t, frame):
        return Header(stamp=Time(sec=t // 10**9, nanosec=t % 10**9), frame_id=frame)

    out = []
    tf = T["tf2_msgs/msg/TFMessage"](transforms=[T["geometry_msgs/msg/TransformStamped"](
        header=header(0, "base_link"), child_frame_id="center_depth_optical_frame",
        transform=T["geometry_msgs/msg/Transform"](translation=Vector3(x=0.0, y=0.0, z=1.3),
                                                   rotation=Quaternion(x=-0.5, y=0.5, z=-0.5, w=0.5)))])
    out.append(("/tf_static", tf, 0))
    for f in range(2):
        t = f * 66_666_667
        depth = (np.arange(W * H, dtype=np.uint16) * 37 + 900 + f).reshape(H, W)
        out.append(("/camera/center/depth/image_rect_raw", T["sensor_msgs/msg/Image"](
            header=header(t, "center_depth_optical_frame"), height=H, width=W, encoding="16UC1", is_bigendian=0,
            step=W * 2, data=depth.view(np.uint8).reshape(-1)), t))
        out.append(("/camera/center/depth/camera_info", T["sensor_msgs/msg/CameraInfo"](
            header=header(t, "center_depth_optical_frame"), height=H, width=W, distortion_model="plumb_bob",
            d=np.zeros(5), k=np.array([4.0, 0, 3.5, 0, 4.0, 2.5, 0, 0, 1]), r=np.eye(3).reshape(-1),
            p=np.array([4.0, 0, 3.5, 0, 0, 4.0, 2.5, 0, 0, 0, 1, 0]), binning_x=0, binning_y=0,
            roi=ROI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)), t))
        out.append(("/camera/center/imu", T["sensor_msgs/msg/Imu"](
            header=header(t, "center_imu_optical_frame"), orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=np.zeros(9), angular_velocity=Vector3(x=0.01, y=0.0, z=0.0),
            angular_velocity_covariance=np.zeros(9), linear_acceleration=Vector3(x=0.0, y=9.8, z=0.0),
            linear_acceleration_covariance=np.zeros(9)), t))
    return [(topic, msg.__msgtype__, bytes(ts.serialize_cdr(msg, msg.__msgtype__)), t) for topic, msg, t in out]


def main():
    msgs = messages()
    rec_dir = os.path.join(HERE, "seeds", "mcap_recording")
    cdr_dir = os.path.join(HERE, "seeds", "cdr_messages")
    os.makedirs(rec_dir, exist_ok=True)
    os.makedirs(cdr_dir, exist_ok=True)
    for name, comp in [("zstd", CompressionType.ZSTD), ("lz4", CompressionType.LZ4), ("none", CompressionType.NONE)]:
        with open(os.path.join(rec_dir, f"tiny_{name}.mcap"), "wb") as f:
            w = Writer(f, chunk_size=400, compression=comp)
            w.start(profile="ros2", library="pedrisk fuzz seeds")
            schemas, channels = {}, {}
            for topic, ty, data, t in msgs:
                if ty not in schemas:
                    schemas[ty] = w.register_schema(name=ty, encoding="ros2msg", data=b"")
                if topic not in channels:
                    channels[topic] = w.register_channel(topic=topic, message_encoding="cdr", schema_id=schemas[ty])
                w.add_message(channel_id=channels[topic], log_time=t, publish_time=t, data=data)
            w.finish()
    seen = set()
    for topic, ty, data, _ in msgs:
        if ty in seen:
            continue
        seen.add(ty)
        with open(os.path.join(cdr_dir, ty.replace("/", "_") + ".cdr"), "wb") as f:
            f.write(data)
    print(f"seeds in {os.path.join(HERE, 'seeds')}")


if __name__ == "__main__":
    main()
