#!/usr/bin/env python3
"""pedrisk.risk (the Rust stage through PyO3) against a pure-numpy loop over
objects (python/tests/test_pedrisk.py's reference) on the same random
states: the agreement and the speed ratio, medians of several runs.

    scripts/bench_risk_python.py [--states N] [--per-frame K] [--repeats R]
"""

import argparse
import pathlib
import statistics
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "python" / "tests"))

import numpy as np  # noqa: E402

import pedrisk  # noqa: E402
from test_pedrisk import random_frames, reference_risk  # noqa: E402


def median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=10_000)
    ap.add_argument("--per-frame", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    frames_n = args.states // args.per_frame
    states, frames = random_frames(frames_n, args.per_frame)
    cfg = pedrisk.Config()
    params = cfg.to_dict()["risk"]
    k = args.per_frame
    rust_s, got = median_time(lambda: pedrisk.risk(states, cfg, frames), args.repeats)
    numpy_s, want = median_time(
        lambda: np.concatenate([reference_risk(states[f * k:(f + 1) * k], params) for f in range(frames_n)]),
        max(1, args.repeats // 2),
    )
    err = float(np.max(np.abs(got - want)))
    print(f"{len(states)} states in frames of {k}: max |pedrisk.risk - numpy| = {err:.2e}")
    print(f"pedrisk.risk {rust_s * 1e3:.2f} ms, numpy loop over objects {numpy_s * 1e3:.1f} ms: "
          f"{numpy_s / rust_s:.0f}x (medians)")
    return 0 if err < 1e-12 else 1


if __name__ == "__main__":
    sys.exit(main())
