#!/usr/bin/env python3
"""Recomputes `pedrisk correlate`'s Spearman matrix with scipy.stats.spearmanr
from the same samples and checks every entry to 1e-9.

    python3 scripts/check_spearman.py OUT_DIR   (holding correlate_samples.csv and spearman.csv)
"""
import csv
import os
import sys

import numpy as np
from scipy.stats import spearmanr


def fail(msg):
    print(f"check_spearman: FAIL: {msg}")
    sys.exit(1)


def main():
    if len(sys.argv) != 2:
        fail("usage: check_spearman.py OUT_DIR")
    d = sys.argv[1]
    with open(os.path.join(d, "correlate_samples.csv")) as f:
        rows = list(csv.reader(f))
    names, data = rows[0], np.array([[float(x) for x in r] for r in rows[1:]])
    with open(os.path.join(d, "spearman.csv")) as f:
        m = list(csv.reader(f))
    if m[0][1:] != names or [r[0] for r in m[1:]] != names:
        fail("spearman.csv names differ from the samples' columns")
    ours = np.array([[float(x) for x in r[1:]] for r in m[1:]])
    theirs = spearmanr(data).statistic
    if theirs.shape != ours.shape:
        fail(f"shapes {ours.shape} vs scipy {theirs.shape}")
    diff = np.nanmax(np.abs(ours - theirs))
    if not np.array_equal(np.isnan(ours), np.isnan(theirs)) or diff > 1e-9:
        fail(f"largest difference from scipy {diff:.3e}")
    print(f"check_spearman: OK: {len(names)}×{len(names)} matrix from {len(data)} samples, "
          f"largest difference from scipy.stats.spearmanr {diff:.1e}")


if __name__ == "__main__":
    main()
