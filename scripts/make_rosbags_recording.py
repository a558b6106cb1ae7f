#!/usr/bin/env python3
"""Writes a short realsense-ros-style recording with an independent writer,
the `rosbags` package (rosbag2 version 9, MCAP storage), for `pedrisk
replay` to read: three cameras (left, center, right) with 16UC1 depth
images and CameraInfo on the realsense-ros topic names, the IMU of the
center camera, and tf_static. The depth shows a flat floor 1.3 m below the
cameras (each camera pitched 15° down) and a box 2 m ahead.

    python3 scripts/make_rosbags_recording.py OUT_DIR [--frames 30]
        [--drop-camera NAME] [--wrong-schema NAME] [--swap-frames]

For the bad-input tests: --drop-camera leaves that camera's topics out,
--wrong-schema writes that camera's depth topic as
sensor_msgs/msg/CompressedImage, --swap-frames writes every 10th frame's
images after the next frame's (out-of-order stamps).

Prints the numbers of messages written per topic.
"""
import argparse
import math

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

W, H = 480, 848
FX = FY = 424.0 / math.tan(math.radians(87.0 / 2))
CX, CY = (W - 1) / 2, (H - 1) / 2
CAMERAS = [("left", 57.0), ("center", 0.0), ("right", -57.0)]
PITCH = math.radians(15.0)


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


# Optical frame (z forward, x right, y down) to body (x forward, y left, z up).
BODY_FROM_OPTICAL = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], dtype=float)


def quat(m):
    w = math.sqrt(max(0.0, 1 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + m[0, 0] - m[1, 1] - m[2, 2])) / 2, m[2, 1] - m[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - m[0, 0] + m[1, 1] - m[2, 2])) / 2, m[0, 2] - m[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - m[0, 0] - m[1, 1] + m[2, 2])) / 2, m[1, 0] - m[0, 1])
    return x, y, z, w


def depth_image(ego_from_opt, t):
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    rays = np.stack([(u - CX) / FX, (v - CY) / FY, np.ones_like(u, dtype=float)], -1) @ ego_from_opt.T
    z = np.full((H, W), np.inf)
    down = rays[..., 2] < -1e-6
    z[down] = 1.3 / -rays[..., 2][down]  # the floor, in units of optical z
    # The front face of a box 2 m ahead (|y| < 0.3 m, 1 m high), coming closer at 0.5 m/s.
    x0 = 2.0 - 0.5 * t
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (x0 - 0.0) / rays[..., 0]
        height = 1.3 + s * rays[..., 2]
        hit = (rays[..., 0] > 0) & (np.abs(s * rays[..., 1]) < 0.3) & (height > 0) & (height < 1.0)
    z = np.where(hit & (s < z), s, z)
    mm = np.where(np.isfinite(z) & (z < 10.0), np.round(z * 1000), 0).astype(np.uint16)
    return mm


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--drop-camera")
    ap.add_argument("--wrong-schema")
    ap.add_argument("--swap-frames", action="store_true")
    args = ap.parse_args()
    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Image, Info, Imu = T["sensor_msgs/msg/Image"], T["sensor_msgs/msg/CameraInfo"], T["sensor_msgs/msg/Imu"]
    TFMessage, TransformStamped = T["tf2_msgs/msg/TFMessage"], T["geometry_msgs/msg/TransformStamped"]
    Transform, Vector3, Quaternion = T["geometry_msgs/msg/Transform"], T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    ROI = T["sensor_msgs/msg/RegionOfInterest"]
    Compressed = T["sensor_msgs/msg/CompressedImage"]

    def header(t_ns, frame):
        return Header(stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id=frame)

    counts = {}
    with Writer(args.out, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}

        def put(topic, msg, t_ns):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msg.__msgtype__, typestore=ts)
            w.write(conns[topic], t_ns, ts.serialize_cdr(msg, msg.__msgtype__))
            counts[topic] = counts.get(topic, 0) + 1

        poses = {}
        tfs = []
        for name, yaw in CAMERAS:
            r = rot_z(math.radians(yaw)) @ rot_y(PITCH) @ BODY_FROM_OPTICAL
            poses[name] = r
            x, y, z, qw = quat(r)
            for child in [f"{name}_depth_optical_frame"] + ([f"{name}_imu_optical_frame"] if name == "center" else []):
                tfs.append(TransformStamped(header=header(0, "base_link"), child_frame_id=child, transform=Transform(
                    translation=Vector3(x=0.0, y=0.0, z=1.3), rotation=Quaternion(x=x, y=y, z=z, w=qw))))
        put("/tf_static", TFMessage(transforms=tfs), 0)
        r_imu = poses["center"]
        g_opt = r_imu.T @ np.array([0.0, 0.0, 9.80665])  # specific force at rest, in the IMU (optical) frame
        held = []
        for f in range(args.frames):
            t = f / 15.0
            t_ns = int(round(t * 1e9))
            for name, _ in CAMERAS:
                if name == args.drop_camera:
                    continue
                frame = f"{name}_depth_optical_frame"
                d = depth_image(poses[name], t)
                topic = f"/camera/{name}/depth/image_rect_raw"
                if name == args.wrong_schema:
                    put(topic, Compressed(header=header(t_ns, frame), format="png", data=d.view(np.uint8).reshape(-1)), t_ns)
                else:
                    img = Image(header=header(t_ns, frame), height=H, width=W,
                        encoding="16UC1", is_bigendian=0, step=W * 2, data=d.view(np.uint8).reshape(-1))
                    if args.swap_frames and f % 10 == 5:
                        held.append((topic, img, t_ns))
                    else:
                        put(topic, img, t_ns)
                put(f"/camera/{name}/depth/camera_info", Info(header=header(t_ns, frame), height=H, width=W,
                    distortion_model="plumb_bob", d=np.zeros(5), k=np.array([FX, 0, CX, 0, FY, CY, 0, 0, 1.0]),
                    r=np.eye(3).reshape(-1), p=np.array([FX, 0, CX, 0, 0, FY, CY, 0, 0, 0, 1.0, 0]), binning_x=0,
                    binning_y=0, roi=ROI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)), t_ns)
            for k in range(13):
                ti = int(round((t + k / 200.0) * 1e9))
                put("/camera/center/imu", Imu(header=header(ti, "center_imu_optical_frame"),
                    orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=np.r_[-1.0, np.zeros(8)],
                    angular_velocity=Vector3(x=0.0, y=0.0, z=0.0), angular_velocity_covariance=np.zeros(9),
                    linear_acceleration=Vector3(x=g_opt[0], y=g_opt[1], z=g_opt[2]),
                    linear_acceleration_covariance=np.zeros(9)), ti)
            if f % 10 == 6:
                for topic, img, stamp in held:
                    put(topic, img, stamp)
                held.clear()
    for topic, n in sorted(counts.items()):
        print(f"{topic} {n}")


if __name__ == "__main__":
    main()
