#!/usr/bin/env python3
"""Lead time lost by perception: per scene, the seconds from an object's
first visible frame to its first *usable* track.

For each episode directory (as `pedrisk evaluate --out` writes them: one per
scene, `truth.csv`, `states.csv`, `report.json`):

* an object is *visible* in a frame when it lies within the vest's tracking
  view (`[metrics]` track_fov_deg and track_range_m of the run's
  report.json), as the tracking scores count it;
* its true ego-frame velocity is the central difference of its true
  positions (the ego frame's velocity is the derivative of the ego-frame
  position, docs/decisions.md);
* a track is *usable* for it in a frame when the nearest track lies within
  the match gate (match_gate_m) and its velocity is within --vel-tol m/s of
  the true one: only then can TTC and the risk model warn on time.

The lead lost is first usable - first visible, per object. Printed per
scene: objects seen, objects never usable, and the median and largest lead
lost (s). A walker closing at 2.5 m/s from 8.5 m reaches the 1 m bubble in
3 s, the whole lead of the ideal warning, so every 0.1 s lost here is lost
warning.

    python3 scripts/lead_time.py RUN_DIR [RUN_DIR ...] [--vel-tol 0.5] [--json FILE] [--expect-none-lost]

Exit code 2 on an unreadable run directory; 1 with --expect-none-lost when
some lead was lost.
"""
import argparse
import csv
import json
import math
import os
import statistics
import sys
from collections import defaultdict


def read(path, with_velocity):
    rows = defaultdict(dict)  # t -> id -> (x, y[, vx, vy])
    with open(path) as f:
        for r in csv.DictReader(f):
            t = round(float(r["t_s"]), 6)
            v = (float(r["px_m"]), float(r["py_m"]))
            if with_velocity:
                v += (float(r["vx_mps"]), float(r["vy_mps"]))
            rows[t][int(r["id"])] = v
    return rows


def true_velocities(truth):
    """Central differences of each object's positions (one-sided at the ends)."""
    times = sorted(truth)
    vel = defaultdict(dict)
    for k, t in enumerate(times):
        for oid, (x, y) in truth[t].items():
            a = times[k - 1] if k > 0 and oid in truth[times[k - 1]] else t
            b = times[k + 1] if k + 1 < len(times) and oid in truth[times[k + 1]] else t
            if a == b:
                continue
            (xa, ya), (xb, yb) = truth[a][oid], truth[b][oid]
            vel[t][oid] = ((xb - xa) / (b - a), (yb - ya) / (b - a))
    return vel


def episode(run, vel_tol):
    report = json.load(open(os.path.join(run, "report.json")))
    m = report["config"]["metrics"]
    gate, fov, rng = m["match_gate_m"], m["track_fov_deg"], m["track_range_m"]
    truth = read(os.path.join(run, "truth.csv"), False)
    tracks = read(os.path.join(run, "states.csv"), True)
    vel = true_velocities(truth)
    first_seen, first_usable = {}, {}
    for t in sorted(truth):
        for oid, (x, y) in truth[t].items():
            if math.hypot(x, y) > rng or abs(math.degrees(math.atan2(y, x))) > fov / 2:
                continue
            first_seen.setdefault(oid, t)
            if oid in first_usable or oid not in vel[t]:
                continue
            near = min(tracks.get(t, {}).values(), key=lambda s: math.hypot(s[0] - x, s[1] - y), default=None)
            if near is None or math.hypot(near[0] - x, near[1] - y) > gate:
                continue
            vx, vy = vel[t][oid]
            if math.hypot(near[2] - vx, near[3] - vy) <= vel_tol:
                first_usable[oid] = t
    lost = [first_usable[o] - first_seen[o] for o in first_seen if o in first_usable]
    return {
        "scene": report["scene"],
        "objects": len(first_seen),
        "never_usable": len(first_seen) - len(lost),
        "median_s": statistics.median(lost) if lost else None,
        "max_s": max(lost) if lost else None,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--vel-tol", type=float, default=0.5, help="a usable track's velocity error, m/s")
    ap.add_argument("--json", help="also write the rows as JSON")
    ap.add_argument("--expect-none-lost", action="store_true",
                    help="exit 1 unless every object is usable within a frame of its first visible one "
                         "(true of experiment 1, whose states are the truth: the measurement's own check)")
    a = ap.parse_args()
    rows = []
    for run in a.runs:
        try:
            rows.append(episode(run, a.vel_tol))
        except (OSError, KeyError, ValueError) as e:
            print(f"lead_time: {run}: {e}", file=sys.stderr)
            return 2
    fmt = lambda v: "-" if v is None else f"{v:.2f}"
    print(f"{'scene':<22} {'objects':>7} {'never usable':>12} {'median lost s':>13} {'max lost s':>10}")
    for r in rows:
        print(f"{r['scene']:<22} {r['objects']:>7} {r['never_usable']:>12} {fmt(r['median_s']):>13} {fmt(r['max_s']):>10}")
    all_lost = [r["median_s"] for r in rows if r["median_s"] is not None]
    if all_lost:
        print(f"{'median over scenes':<22} {sum(r['objects'] for r in rows):>7} "
              f"{sum(r['never_usable'] for r in rows):>12} {fmt(statistics.median(all_lost)):>13}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    # One frame is allowed: at a static obstacle's nearest point (which slides
    # along its footprint as the wearer passes) the finite difference of the
    # true positions is not the point's own velocity in every frame.
    if a.expect_none_lost and any(r["never_usable"] or (r["max_s"] or 0) > 0.1 for r in rows):
        print("lead_time: lead lost where none was expected", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
