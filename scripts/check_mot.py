#!/usr/bin/env python3
"""Cross-checks pedrisk's tracking scores with py-motmetrics.

For each run directory (one per episode, as `pedrisk evaluate --out`
writes them), reads truth.csv and states.csv, keeps what lies in the
vest's view (the `[metrics]` track_fov_deg / track_range_m of the run's
report.json), gives motmetrics the same Euclidean distances with the
same gate (match_gate_m; pairs beyond it are NaN, motmetrics' "do not
pair"), and compares MOTA, IDF1 and ID switches with report.json's
"tracking" block.

Static structure (walls, kerbs) is scored in its own table, not by MOTA:
truth ids listed in report.json's tracking.structure.truth_ids and track
ids from 1 000 000 000 up (the structure tracker's) are left out here as
pedrisk leaves them out, and pedrisk's structure table is printed beside.

    python3 scripts/check_mot.py RUN_DIR [RUN_DIR ...] [--tol 0.005]

Exit code 1 on any disagreement beyond the tolerance.
"""
import argparse
import csv
import json
import math
import os
import sys
from collections import defaultdict

import motmetrics as mm
import numpy as np


STRUCTURE_ID_BASE = 1_000_000_000


def read_frames(path, fov_deg, range_m, skip=lambda i: False):
    frames = defaultdict(list)
    with open(path) as f:
        for r in csv.DictReader(f):
            t = round(float(r["t_s"]), 6)
            x, y = float(r["px_m"]), float(r["py_m"])
            frames[t]  # a frame with nothing in view is still a frame
            if skip(int(r["id"])):
                continue
            if math.hypot(x, y) <= range_m and abs(math.degrees(math.atan2(y, x))) <= fov_deg / 2:
                frames[t].append((int(r["id"]), x, y))
    return frames


def check(run, tol):
    report = json.load(open(os.path.join(run, "report.json")))
    ours = report["tracking"]
    m = report["config"]["metrics"]
    gate, fov, rng = m["match_gate_m"], m["track_fov_deg"], m["track_range_m"]
    structure = ours.get("structure", {})
    walls = set(structure.get("truth_ids", []))
    truth = read_frames(os.path.join(run, "truth.csv"), fov, rng, lambda i: i in walls)
    tracks = read_frames(os.path.join(run, "states.csv"), fov, rng, lambda i: i >= STRUCTURE_ID_BASE)
    acc = mm.MOTAccumulator(auto_id=True)
    for t in sorted(truth):
        o, h = truth[t], tracks.get(t, [])
        a = np.array([[x, y] for _, x, y in o]).reshape(-1, 2)
        b = np.array([[x, y] for _, x, y in h]).reshape(-1, 2)
        d = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)) if len(o) and len(h) else np.empty((len(o), len(h)))
        d[d > gate] = np.nan
        acc.update([i for i, _, _ in o], [i for i, _, _ in h], d)
    mh = mm.metrics.create()
    s = mh.compute(acc, metrics=["mota", "idf1", "num_switches", "num_misses", "num_false_positives", "num_objects"])
    theirs = {k: float(s[k].iloc[0]) for k in s.columns}
    rows = [
        ("MOTA", ours["mota"], theirs["mota"], tol),
        ("IDF1", ours["idf1"], theirs["idf1"], tol),
        ("ID switches", ours["id_switches"], theirs["num_switches"], 0),
        ("misses", ours["misses"], theirs["num_misses"], 0),
        ("false positives", ours["false_positives"], theirs["num_false_positives"], 0),
        ("truth detections", ours["truth_detections"], theirs["num_objects"], 0),
    ]
    ok = True
    for name, a, b, tl in rows:
        same = (math.isnan(a) and math.isnan(b)) or abs(a - b) <= tl + 1e-9
        ok &= same
        flag = "ok" if same else "DIFFERS"
        print(f"  {report['scene']:<22} {name:<17} pedrisk {a:>10.4f}  motmetrics {b:>10.4f}  {flag}")
    if structure.get("truth_in_view") or structure.get("segment_detections"):
        n = structure["truth_in_view"]
        recall = structure["recalled"] / n if n else float("nan")
        print(f"  {report['scene']:<22} structure (not in MOTA): truth ids {sorted(walls)}, recall {recall:.3f}, "
              f"{structure['segment_tracks']} segment tracks, {structure['false_segments']} false")
    return ok


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--tol", type=float, default=0.005)
    args = ap.parse_args()
    print(f"check_mot: motmetrics {mm.__version__}")
    bad = [r for r in args.runs if not check(r, args.tol)]
    if bad:
        print(f"check_mot: FAIL: {len(bad)} of {len(args.runs)} runs disagree: {' '.join(bad)}")
        sys.exit(1)
    print(f"check_mot: ok, {len(args.runs)} runs agree")


if __name__ == "__main__":
    main()
