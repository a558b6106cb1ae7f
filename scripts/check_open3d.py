#!/usr/bin/env python3
"""Cross-checks pedrisk's ground plane and clusters with Open3D.

Reads what `pedrisk perceive SCENE --out DIR` writes: cloud_voxels.f32 (the
voxel-grid cloud pedrisk fitted), cloud_full.f32 (every valid pixel of the
three cameras) and perception.json. On the voxel cloud, Open3D's RANSAC
plane (segment_plane) must agree with pedrisk's within 1° and 2 cm, and
DBSCAN on the object points above Open3D's plane must find as many
clusters of at least `cluster_min_points` points. Then it times Open3D's
voxel grid + RANSAC + DBSCAN on the full cloud and prints it beside
pedrisk's time, in all and (with `--pedrisk`) stage by stage: the voxel grid
(with building the cloud) against Fuse, RANSAC against the ground fit, DBSCAN
against the clustering (writes DIR/open3d.json).

pedrisk's time is one thread's (`perceive` times its stages on one thread),
so Open3D is timed on one thread too (OpenMP limited to one thread, in a
child process: the limit must be set before Open3D is loaded), and also with
its default threads, for reference; the like-for-like ratio is the first.

With `--pedrisk BIN` the two are timed interleaved: in each of `--repeats`
rounds Open3D runs once (one thread) and then `BIN perceive` re-runs the
same frame (its own median of 31 repetitions, into a temporary directory
whose voxel cloud must equal DIR's). The ratio is the median of the rounds'
ratios, so that a slow spell of this shared machine falls on both sides of
it rather than on one (measured apart, one run's ratio moved from 82× to
105× with nothing changed).

    python3 scripts/check_open3d.py DIR [--eps 0.2] [--repeats 5] [--pedrisk BIN]
"""
import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import open3d as o3d


def load(path):
    return np.fromfile(path, dtype="<f4").reshape(-1, 3).astype(np.float64)


def plane_of(pcd, inlier_m, iterations):
    (a, b, c, d), inliers = pcd.segment_plane(distance_threshold=inlier_m, ransac_n=3, num_iterations=iterations)
    n = np.array([a, b, c])
    k = np.linalg.norm(n)
    n, d = n / k, d / k
    if n[2] < 0:
        n, d = -n, -d
    return n, d, inliers


def clusters_above(points, n, d, band, top, eps, min_points):
    h = points @ n + d
    obj = points[(h > band) & (h <= top)]
    if len(obj) == 0:
        return 0, obj
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(obj))
    labels = np.asarray(pcd.cluster_dbscan(eps=eps, min_points=1))
    sizes = np.bincount(labels[labels >= 0])
    return int((sizes >= min_points).sum()), obj


# Open3D's steps, paired with pedrisk's stages for the per-stage comparison:
# the cloud built and voxelised against Fuse (which deprojects and voxelises),
# RANSAC against the ground fit, DBSCAN against the clustering.
STAGES = (("voxel", "fuse"), ("plane", "ground"), ("clusters", "cluster"))


def open3d_stages(full, prm, args):
    """Wall time (ms) of each of Open3D's steps on the full cloud, and their total."""
    t0 = time.perf_counter()
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(full))
    t_build = time.perf_counter()
    down = cloud.voxel_down_sample(prm["voxel_m"])
    t1 = time.perf_counter()
    n2, d2, _ = plane_of(down, prm["inlier_m"], args.iterations)
    t2 = time.perf_counter()
    clusters_above(np.asarray(down.points), n2, d2, prm["ground_band_m"], prm["max_height_m"], args.eps,
                   prm["cluster_min_points"])
    t3 = time.perf_counter()
    ms = lambda a, b: (b - a) * 1e3  # noqa: E731
    return {"build": ms(t0, t_build), "voxel": ms(t0, t1), "plane": ms(t1, t2), "clusters": ms(t2, t3),
            "total": ms(t0, t3), "voxels": len(down.points)}


def open3d_once(full, prm, args):
    """Wall time (ms) of Open3D's voxel grid + RANSAC + DBSCAN on the full cloud."""
    return open3d_stages(full, prm, args)["total"]


def median(xs):
    return sorted(xs)[len(xs) // 2]


def time_open3d(full, prm, args):
    """Median wall time (ms) of Open3D's pipeline over the repeats."""
    return median([open3d_once(full, prm, args) for _ in range(args.repeats)])


PEDRISK_REPEATS = 31


def pedrisk_once(args, ours, tmp, voxels):
    """`perceive`'s median times (ms: fuse, ground, cluster, total) for the
    frame of DIR, re-run into tmp (its voxel cloud must be `voxels`, DIR's bytes)."""
    cmd = [args.pedrisk, "perceive", ours["scene"], "--frame", str(ours["frame"]), "--noise", ours["noise"],
           "--repeats", str(PEDRISK_REPEATS), "--out", tmp, "--force"]
    subprocess.run(cmd, check=True, capture_output=True)
    with open(os.path.join(tmp, "cloud_voxels.f32"), "rb") as f:
        if f.read() != voxels:
            sys.exit(f"check_open3d: FAIL: {' '.join(cmd)} gave another voxel cloud than {args.dir}'s")
    return json.load(open(os.path.join(tmp, "perception.json")))["timing_ms"]


def time_interleaved(full, prm, args, ours):
    """Rounds of Open3D once and pedrisk once: (Open3D's step times, pedrisk's
    stage times) per round, in ms."""
    rounds = []
    with open(os.path.join(args.dir, "cloud_voxels.f32"), "rb") as f:
        voxels = f.read()
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeats):
            o = open3d_stages(full, prm, args)
            rounds.append((o, pedrisk_once(args, ours, os.path.join(tmp, "run"), voxels)))
    return rounds


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--eps", type=float, default=0.2, help="DBSCAN radius, m")
    ap.add_argument("--iterations", type=int, default=1000, help="Open3D RANSAC iterations")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--time-only", action="store_true", help="only time Open3D; print {\"open3d_ms\": …}")
    ap.add_argument("--pedrisk", help="the pedrisk binary: time it interleaved with Open3D (see above)")
    args = ap.parse_args()
    o3d.utility.random.seed(0)
    ours = json.load(open(os.path.join(args.dir, "perception.json")))
    prm = ours["params"]
    if args.time_only:
        full = load(os.path.join(args.dir, "cloud_full.f32"))
        if args.pedrisk:
            print(json.dumps({"rounds": time_interleaved(full, prm, args, ours)}))
        else:
            print(json.dumps({"open3d_ms": time_open3d(full, prm, args)}))
        return
    if ours["plane"] is None:
        print("check_open3d: FAIL: pedrisk found no ground in this frame")
        sys.exit(1)
    voxels = load(os.path.join(args.dir, "cloud_voxels.f32"))
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(voxels))
    n, d, inliers = plane_of(pcd, prm["inlier_m"], args.iterations)
    our_n, our_d = np.array(ours["plane"]["normal"]), ours["plane"]["d"]
    angle = math.degrees(math.acos(min(1.0, abs(float(n @ our_n)))))
    dd = abs(d - our_d)
    count, _ = clusters_above(voxels, n, d, prm["ground_band_m"], prm["max_height_m"], args.eps,
                              prm["cluster_min_points"])
    ok = angle < 1.0 and dd < 0.02 and count == len(ours["clusters"])
    print(f"check_open3d: Open3D {o3d.__version__}, {ours['scene']} frame {ours['frame']} ({ours['noise']}), "
          f"{len(voxels)} voxel points")
    print(f"  ground normal: Open3D {np.round(n, 4)}  pedrisk {np.round(our_n, 4)}  angle {angle:.3f}°")
    print(f"  ground offset: Open3D {d:.4f} m  pedrisk {our_d:.4f} m  |Δ| {dd * 100:.2f} cm")
    print(f"  clusters (≥ {prm['cluster_min_points']} points): Open3D DBSCAN (eps {args.eps} m) {count}  "
          f"pedrisk {len(ours['clusters'])}")

    # Open3D's whole pipeline on the full cloud, for the runtime comparison.
    full = load(os.path.join(args.dir, "cloud_full.f32"))
    o3d_ms = time_open3d(full, prm, args)
    child = [sys.executable, __file__, args.dir, "--time-only", "--eps", str(args.eps),
             "--iterations", str(args.iterations), "--repeats", str(args.repeats)]
    if args.pedrisk:
        child += ["--pedrisk", os.path.abspath(args.pedrisk)]
    one = subprocess.run(child, env={**os.environ, "OMP_NUM_THREADS": "1"}, capture_output=True, text=True,
                         check=True)
    timed = json.loads(one.stdout)
    stages = None
    if args.pedrisk:
        rounds = timed["rounds"]
        o3d_one_ms = median([o["total"] for o, _ in rounds])
        our_ms = median([p["total"] for _, p in rounds])
        ratio = median([o["total"] / p["total"] for o, p in rounds])
        how = f"interleaved, {len(rounds)} rounds: median ratio of the rounds"
        per_run = PEDRISK_REPEATS
        print("  rounds (Open3D one thread ms / pedrisk ms): "
              + ", ".join(f"{o['total']:.0f}/{p['total']:.2f}" for o, p in rounds))
        # Stage by stage, each the median over the rounds of that stage's ratio.
        stages = {}
        for theirs, mine in STAGES:
            stages[theirs] = {
                "open3d_ms": median([o[theirs] for o, _ in rounds]),
                "pedrisk_stage": mine,
                "pedrisk_ms": median([p[mine] for _, p in rounds]),
                "ratio": median([o[theirs] / p[mine] for o, p in rounds if p[mine] > 0]),
            }
        build = median([o["build"] for o, _ in rounds])
        print(f"  by stage (Open3D one thread / pedrisk, median of the rounds): voxel grid "
              f"{stages['voxel']['open3d_ms']:.0f} ms (of it {build:.0f} ms building the cloud from numpy; "
              f"{rounds[0][0]['voxels']} voxels) / fuse {stages['voxel']['pedrisk_ms']:.2f} ms "
              f"({len(voxels)} voxels, from the depth images), "
              f"{stages['voxel']['ratio']:.0f}×; RANSAC plane {stages['plane']['open3d_ms']:.0f} ms / ground "
              f"{stages['plane']['pedrisk_ms']:.2f} ms, {stages['plane']['ratio']:.0f}×; DBSCAN "
              f"{stages['clusters']['open3d_ms']:.0f} ms / clusters {stages['clusters']['pedrisk_ms']:.2f} ms, "
              f"{stages['clusters']['ratio']:.0f}×")
    else:
        o3d_one_ms, our_ms = timed["open3d_ms"], ours["timing_ms"]["total"]
        ratio = o3d_one_ms / our_ms
        how = "timed apart: ratio of the medians"
        per_run = ours["timing_ms"]["repeats"]
    print(f"  runtime: Open3D voxel + RANSAC + DBSCAN on {len(full)} points, median of {args.repeats}: one thread "
          f"{o3d_one_ms:.0f} ms, default threads ({os.cpu_count()} CPUs) {o3d_ms:.0f} ms; pedrisk {our_ms:.2f} ms "
          f"(one thread, median of {per_run} repetitions per run)")
    print(f"  runtime ratio: {ratio:.0f}× faster than Open3D on one thread, {how} "
          f"({o3d_ms / our_ms:.0f}× against its default threads)")
    json.dump({"open3d_version": o3d.__version__, "angle_deg": angle, "offset_diff_m": dd, "clusters_open3d": count,
               "clusters_pedrisk": len(ours["clusters"]), "open3d_ms": o3d_ms, "open3d_one_thread_ms": o3d_one_ms,
               "pedrisk_ms": our_ms, "ratio_one_thread": ratio, "interleaved": bool(args.pedrisk),
               "points_full": len(full), "stages": stages, "agree": bool(ok)},
              open(os.path.join(args.dir, "open3d.json"), "w"), indent=2)
    if not ok:
        print("check_open3d: FAIL: the plane or the cluster count disagrees")
        sys.exit(1)
    print("check_open3d: ok")


if __name__ == "__main__":
    main()
