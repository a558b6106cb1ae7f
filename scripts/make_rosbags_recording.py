#!/usr/bin/env python3
"""Writes a short realsense-ros-style recording with an independent writer,
the `rosbags` package (rosbag2 version 9, MCAP storage), for `pedrisk
replay` to read: three cameras (left, center, right) with 16UC1 depth
images and CameraInfo on the realsense-ros topic names, the IMU of the
center camera, and tf_static. The depth shows a flat floor 1.3 m below the
cameras (each camera pitched 15° down) and a box 2 m ahead.

    python3 scripts/make_rosbags_recording.py OUT_DIR [--frames 30]
        [--drop-camera NAME] [--wrong-schema NAME] [--swap-frames]
        [--layout flat|realsense-ros]

--layout realsense-ros writes the same world the way a realsense-ros 4.x
vest records it: cameras named left_cam, center_cam, right_cam in the /vest
namespace (/vest/<name>/depth/image_rect_raw and camera_info; gyro/sample at
200 Hz and accel/sample at 62.5 Hz apart, as the driver's default), 848 x 480
landscape images from cameras mounted rolled 90 degrees (portrait), and
/tf_static as chains base_link -> <name>_link -> <name>_depth_frame ->
<name>_depth_optical_frame in several messages (the mounts in one, as a
robot description publishes them, each driver's links in its own).

For the bad-input tests: --drop-camera leaves that camera's topics out,
--wrong-schema writes that camera's depth topic as
sensor_msgs/msg/CameraInfo, --swap-frames writes every 10th frame's
images after the next frame's (out-of-order stamps).

Prints the numbers of messages written per topic.
"""
import argparse
import io
import math
import pathlib
import struct

import numpy as np
from PIL import Image as Image_
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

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


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def depth_image(ego_from_opt, t, w=W, h=H):
    cx, cy = (w - 1) / 2, (h - 1) / 2
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    rays = np.stack([(u - cx) / FX, (v - cy) / FY, np.ones_like(u, dtype=float)], -1) @ ego_from_opt.T
    z = np.full((h, w), np.inf)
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
    ap.add_argument("--layout", choices=["flat", "realsense-ros"], default="flat")
    ap.add_argument("--ros1", action="store_true",
                    help="a ROS 1 bag (OUT is the .bag file), as realsense-ros on ROS 1 records it")
    ap.add_argument("--compressed-depth", action="store_true",
                    help="depth as image_transport's compressedDepth (16UC1 PNG, by Pillow) on <topic>/compressedDepth")
    args = ap.parse_args()
    ros = args.layout == "realsense-ros"
    img_w, img_h = (H, W) if ros else (W, H)  # realsense-ros: the sensor's own 848 x 480
    ts = get_typestore(Stores.ROS1_NOETIC if args.ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in ts.types:
        # rosbags' ROS 1 store leaves tf2_msgs out; its definition is one line.
        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Image, Imu = T["sensor_msgs/msg/Image"], T["sensor_msgs/msg/Imu"]
    TFMessage, TransformStamped = T["tf2_msgs/msg/TFMessage"], T["geometry_msgs/msg/TransformStamped"]
    Transform, Vector3, Quaternion = T["geometry_msgs/msg/Transform"], T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    ROI = T["sensor_msgs/msg/RegionOfInterest"]
    Compressed = T["sensor_msgs/msg/CompressedImage"]

    def header(t_ns, frame):
        stamp = Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)
        return Header(seq=0, stamp=stamp, frame_id=frame) if args.ros1 else Header(stamp=stamp, frame_id=frame)

    def Info(**kw):
        # ROS 1 names the calibration matrices in capitals.
        if args.ros1:
            kw = {k.upper() if k in ("d", "k", "r", "p") else k: v for k, v in kw.items()}
        return T["sensor_msgs/msg/CameraInfo"](**kw)

    counts = {}
    writer = Writer1(pathlib.Path(args.out)) if args.ros1 else Writer(args.out, version=9, storage_plugin=StoragePlugin.MCAP)
    serialize = ts.serialize_ros1 if args.ros1 else ts.serialize_cdr
    with writer as w:
        conns = {}

        def put(topic, msg, t_ns):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msg.__msgtype__, typestore=ts)
            w.write(conns[topic], t_ns, serialize(msg, msg.__msgtype__))
            counts[topic] = counts.get(topic, 0) + 1

        poses = {}
        tfs = []

        def link(parent, child, r, xyz=(0.0, 0.0, 0.0)):
            x, y, z, qw = quat(r)
            return TransformStamped(header=header(0, parent), child_frame_id=child, transform=Transform(
                translation=Vector3(x=xyz[0], y=xyz[1], z=xyz[2]), rotation=Quaternion(x=x, y=y, z=z, w=qw)))

        driver_msgs = []
        for name, yaw in CAMERAS:
            r = rot_z(math.radians(yaw)) @ rot_y(PITCH) @ BODY_FROM_OPTICAL
            if ros:
                # The same view from a landscape sensor rolled 90 degrees about its optical axis.
                r = r @ rot_z(math.pi / 2)
                cam = f"{name}_cam"
                mount = r @ BODY_FROM_OPTICAL.T  # base_link <- <cam>_link
                tfs.append(link("base_link", f"{cam}_link", mount, (0.0, 0.0, 1.3)))
                chain = [link(f"{cam}_link", f"{cam}_depth_frame", np.eye(3)),
                         link(f"{cam}_depth_frame", f"{cam}_depth_optical_frame", BODY_FROM_OPTICAL)]
                if name == "center":
                    for kind in ("gyro", "accel"):
                        chain.append(link(f"{cam}_depth_frame", f"{cam}_{kind}_optical_frame", BODY_FROM_OPTICAL))
                driver_msgs.append(chain)
            else:
                for child in [f"{name}_depth_optical_frame"] + ([f"{name}_imu_optical_frame"] if name == "center" else []):
                    tfs.append(link("base_link", child, r, (0.0, 0.0, 1.3)))
            poses[name] = r
        # The drivers' links first, the mounts after: any order must do.
        for chain in reversed(driver_msgs):
            put("/tf_static", TFMessage(transforms=chain), 0)
        put("/tf_static", TFMessage(transforms=tfs), 0)

        def topic_of(name, leaf):
            return f"/vest/{name}_cam/{leaf}" if ros else f"/camera/{name}/{leaf}"

        def frame_of(name, kind):
            return f"{name}_cam_{kind}_optical_frame" if ros else f"{name}_{kind}_optical_frame"
        r_imu = poses["center"]
        g_opt = r_imu.T @ np.array([0.0, 0.0, 9.80665])  # specific force at rest, in the IMU (optical) frame
        held = []
        for f in range(args.frames):
            t = f / 15.0
            t_ns = int(round(t * 1e9))
            for name, _ in CAMERAS:
                if name == args.drop_camera:
                    continue
                frame = frame_of(name, "depth")
                d = depth_image(poses[name], t, img_w, img_h)
                topic = topic_of(name, "depth/image_rect_raw")
                if name == args.wrong_schema:
                    put(topic, Info(header=header(t_ns, frame), height=img_h, width=img_w, distortion_model="plumb_bob",
                        d=np.zeros(5), k=np.zeros(9), r=np.eye(3).reshape(-1), p=np.zeros(12), binning_x=0, binning_y=0,
                        roi=ROI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)), t_ns)
                elif args.compressed_depth:
                    # compressed_depth_image_transport: ConfigHeader {int32 format; float depthParam[2]} + PNG.
                    png = io.BytesIO()
                    Image_.fromarray(d.astype(np.uint16)).save(png, format="PNG")
                    data = struct.pack("<iff", 0, 0.0, 0.0) + png.getvalue()
                    put(topic + "/compressedDepth", Compressed(header=header(t_ns, frame), format="16UC1; compressedDepth png",
                        data=np.frombuffer(data, dtype=np.uint8)), t_ns)
                else:
                    img = Image(header=header(t_ns, frame), height=img_h, width=img_w,
                        encoding="16UC1", is_bigendian=0, step=img_w * 2, data=d.view(np.uint8).reshape(-1))
                    if args.swap_frames and f % 10 == 5:
                        held.append((topic, img, t_ns))
                    else:
                        put(topic, img, t_ns)
                cx, cy = (img_w - 1) / 2, (img_h - 1) / 2
                put(topic_of(name, "depth/camera_info"), Info(header=header(t_ns, frame), height=img_h, width=img_w,
                    distortion_model="plumb_bob", d=np.zeros(5), k=np.array([FX, 0, cx, 0, FY, cy, 0, 0, 1.0]),
                    r=np.eye(3).reshape(-1), p=np.array([FX, 0, cx, 0, 0, FY, cy, 0, 0, 0, 1.0, 0]), binning_x=0,
                    binning_y=0, roi=ROI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)), t_ns)
            def imu_msg(ti, frame, accel=True):
                a = g_opt if accel else np.zeros(3)
                return Imu(header=header(ti, frame),
                    orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=np.r_[-1.0, np.zeros(8)],
                    angular_velocity=Vector3(x=0.0, y=0.0, z=0.0), angular_velocity_covariance=np.zeros(9),
                    linear_acceleration=Vector3(x=a[0], y=a[1], z=a[2]), linear_acceleration_covariance=np.zeros(9))

            if ros:
                # realsense-ros's default: gyro at 200 Hz and accel at 62.5 Hz on topics of their own, in stamp order.
                samples = [(t + k / 200.0, "gyro") for k in range(13)] + [(t + k * 0.016, "accel") for k in range(4)]
                for ts_, kind in sorted(samples):
                    ti = int(round(ts_ * 1e9))
                    put(topic_of("center", f"{kind}/sample"), imu_msg(ti, frame_of("center", kind), kind == "accel"), ti)
            else:
                for k in range(13):
                    ti = int(round((t + k / 200.0) * 1e9))
                    put(topic_of("center", "imu"), imu_msg(ti, frame_of("center", "imu")), ti)
            if f % 10 == 6:
                for topic, img, stamp in held:
                    put(topic, img, stamp)
                held.clear()
    for topic, n in sorted(counts.items()):
        print(f"{topic} {n}")


if __name__ == "__main__":
    main()
