#!/usr/bin/env python3
"""Cross-checks pedrisk's particle filter + JPDA with Stone Soup's JPDA.

Generates a shared, seeded scenario: walkers moving with constant
velocity and small random accelerations in the 2D ground frame, seen at
15 Hz with detection probability P_D, Gaussian position noise and uniform
clutter. Writes truth.csv and detections.csv, runs `pedrisk track
detections.csv` (its particle filter + JPDA), runs Stone Soup's JPDA with
Kalman filters on the same detections, and scores both tracks against the
truth with motmetrics (1 m gate). MOTA must agree within --tol (0.05).

    python3 scripts/check_stonesoup.py OUT_DIR [--pedrisk PATH] [--seed N]
"""
import argparse
import csv
import datetime
import os
import subprocess
import sys
import time

import motmetrics as mm
import numpy as np
from stonesoup.dataassociator.neighbour import GNNWith2DAssignment
from stonesoup.dataassociator.probability import JPDA
from stonesoup.deleter.time import UpdateTimeStepsDeleter
from stonesoup.hypothesiser.distance import DistanceHypothesiser
from stonesoup.hypothesiser.probability import PDAHypothesiser
from stonesoup.initiator.simple import MultiMeasurementInitiator
from stonesoup.measures import Mahalanobis
from stonesoup.models.measurement.linear import LinearGaussian
from stonesoup.models.transition.linear import CombinedLinearGaussianTransitionModel, ConstantVelocity
from stonesoup.predictor.kalman import KalmanPredictor
from stonesoup.tracker.simple import MultiTargetMixtureTracker
from stonesoup.types.detection import Clutter, Detection
from stonesoup.types.state import GaussianState
from stonesoup.updater.kalman import KalmanUpdater

DT = 1.0 / 15.0
SIGMA = 0.1  # detection noise, m
P_D = 0.9
AREA = ((1.0, 9.0), (-4.0, 4.0))  # the patch ahead of the wearer, m
CLUTTER_PER_FRAME = 2.0
Q = 0.3  # random acceleration spectral density, m²/s³


def scenario(seed, frames=225, walkers=6):
    rng = np.random.default_rng(seed)
    (x0, x1), (y0, y1) = AREA
    truth, dets = [], []
    state = []
    for i in range(walkers):
        p = np.array([rng.uniform(x0 + 1, x1 - 1), rng.uniform(y0 + 1, y1 - 1)])
        a = rng.uniform(0, 2 * np.pi)
        state.append([100 + i, p, 1.2 * np.array([np.cos(a), np.sin(a)])])
    area = (x1 - x0) * (y1 - y0)
    for f in range(frames):
        t = round(f * DT, 9)
        for s in state:
            i, p, v = s
            if f > 0:
                dv = rng.normal(0, np.sqrt(Q * DT), 2)
                p = p + (v + dv / 2) * DT
                v = v + dv
                # Walkers turn back at the patch's edges.
                for k, (lo, hi) in enumerate(AREA):
                    if not lo + 0.5 < p[k] < hi - 0.5:
                        v[k] = -v[k]
                s[1], s[2] = p, v
            truth.append((t, i, p[0], p[1]))
            if rng.random() < P_D:
                z = p + rng.normal(0, SIGMA, 2)
                dets.append((t, z[0], z[1]))
        for _ in range(rng.poisson(CLUTTER_PER_FRAME)):
            dets.append((t, rng.uniform(x0, x1), rng.uniform(y0, y1)))
    return truth, dets, CLUTTER_PER_FRAME / area


def write(path, header, rows):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)


def read_tracks(path):
    out = {}
    with open(path) as f:
        for r in csv.DictReader(f):
            out.setdefault(round(float(r["t_s"]), 6), []).append((int(r["id"]), float(r["px_m"]), float(r["py_m"])))
    return out


def stonesoup_tracks(dets, clutter_density):
    start = datetime.datetime(2026, 1, 1)
    frames = {}
    for t, x, y in dets:
        frames.setdefault(t, []).append((x, y))
    times = sorted(frames)
    transition = CombinedLinearGaussianTransitionModel([ConstantVelocity(Q), ConstantVelocity(Q)])
    measurement = LinearGaussian(ndim_state=4, mapping=(0, 2), noise_covar=np.eye(2) * SIGMA**2)
    predictor = KalmanPredictor(transition)
    updater = KalmanUpdater(measurement)
    hypothesiser = PDAHypothesiser(predictor=predictor, updater=updater, clutter_spatial_density=clutter_density,
                                   prob_detect=P_D)
    associator = JPDA(hypothesiser=hypothesiser)
    deleter = UpdateTimeStepsDeleter(time_steps_since_update=5)
    init_hyp = DistanceHypothesiser(predictor, updater, measure=Mahalanobis(), missed_distance=3)
    initiator = MultiMeasurementInitiator(
        prior_state=GaussianState(np.zeros((4, 1)), np.diag([0, 1.5**2, 0, 1.5**2])),
        measurement_model=measurement, deleter=deleter, data_associator=GNNWith2DAssignment(init_hyp),
        updater=updater, min_points=3)

    def detector():
        for t in times:
            ts = start + datetime.timedelta(seconds=t)
            yield ts, {Detection(np.array([[x], [y]]), timestamp=ts, measurement_model=measurement)
                       for x, y in frames[t]}

    tracker = MultiTargetMixtureTracker(initiator=initiator, deleter=deleter, detector=detector(),
                                        data_associator=associator, updater=updater)
    out = {}
    started = time.perf_counter()
    ids = {}
    for ts, tracks in tracker:
        t = round((ts - start).total_seconds(), 6)
        for tr in tracks:
            sv = tr.state_vector
            k = ids.setdefault(tr.id, len(ids) + 1)
            out.setdefault(t, []).append((k, float(sv[0]), float(sv[2])))
    ms = (time.perf_counter() - started) * 1e3 / max(1, len(times))
    return out, ms


def mota(truth, tracks, gate=1.0):
    frames = {}
    for t, i, x, y in truth:
        frames.setdefault(round(t, 6), []).append((i, x, y))
    acc = mm.MOTAccumulator(auto_id=True)
    for t in sorted(frames):
        o, h = frames[t], tracks.get(t, [])
        a = np.array([[x, y] for _, x, y in o]).reshape(-1, 2)
        b = np.array([[x, y] for _, x, y in h]).reshape(-1, 2)
        d = np.sqrt(((a[:, None] - b[None]) ** 2).sum(-1)) if len(o) and len(h) else np.empty((len(o), len(h)))
        d[d > gate] = np.nan
        acc.update([i for i, _, _ in o], [i for i, _, _ in h], d)
    s = mm.metrics.create().compute(acc, metrics=["mota", "idf1", "num_switches"])
    return {k: float(s[k].iloc[0]) for k in s.columns}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--pedrisk", default="target/release/pedrisk")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--tol", type=float, default=0.05)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    truth, dets, density = scenario(args.seed)
    write(os.path.join(args.out, "truth.csv"), ["t_s", "id", "px_m", "py_m"], truth)
    write(os.path.join(args.out, "detections.csv"), ["t_s", "x_m", "y_m"], dets)
    # pedrisk told the same models: σ 10 cm at every range, P_D, λ_c, q.
    cfg = os.path.join(args.out, "pedrisk.toml")
    with open(cfg, "w") as f:
        f.write(f"[perception.particle]\nmeas_sigma0_m = {SIGMA}\nmeas_sigma_per_m2 = 0.0\nprocess_accel = {Q}\n"
                f"[perception.particle.jpda]\np_detect = {P_D}\nclutter_density = {density}\n")
    ours_csv = os.path.join(args.out, "pedrisk_tracks.csv")
    run = subprocess.run([args.pedrisk, "track", os.path.join(args.out, "detections.csv"), "--out", ours_csv,
                          "--config", cfg], capture_output=True, text=True)
    if run.returncode != 0:
        print(run.stdout, run.stderr)
        print("check_stonesoup: FAIL: pedrisk track failed")
        sys.exit(1)
    print(run.stdout.strip().splitlines()[0])
    ours = mota(truth, read_tracks(ours_csv))
    ss_tracks, ss_ms = stonesoup_tracks(dets, density)
    theirs = mota(truth, ss_tracks)
    n_frames = len({t for t, *_ in truth})
    print(f"check_stonesoup: {n_frames} frames, {len({i for _, i, *_ in truth})} walkers, {len(dets)} detections "
          f"(P_D {P_D}, σ {SIGMA} m, λ_c {density:.4f}/m²)")
    for k in ["mota", "idf1", "num_switches"]:
        print(f"  {k:<13} pedrisk PF+JPDA {ours[k]:8.4f}   Stone Soup JPDA {theirs[k]:8.4f}")
    print(f"  Stone Soup: {ss_ms:.2f} ms per frame")
    if abs(ours["mota"] - theirs["mota"]) > args.tol:
        print(f"check_stonesoup: FAIL: MOTA differs by more than {args.tol}")
        sys.exit(1)
    print("check_stonesoup: ok")


if __name__ == "__main__":
    main()
