#!/usr/bin/env python3
"""What a perfect predictor would be worth to the risk model on real motion.

`pedrisk evaluate --oracle-paths` makes the risk model follow each object's
true future path (from the ground truth) instead of its constant-velocity
prediction. This script runs the same small grid of risk parameters with the
linear predictor and with the oracle paths on clean ETH/UCY (true states) and
CITR, and chooses like scripts/select_real.py: leave one location out over
ETH, HOTEL, UNIV (students001 + students003) and ZARA (zara01 + zara02),
pooled over the held-out folds; CITR held out whole (its grid point chosen
on all of ETH/UCY). It also prints the best grid point chosen on the data it
scores (in-sample), an optimistic bound.

    python3 scripts/oracle_bound.py target/release/pedrisk OUT_DIR [--quick | --wide]

writes OUT_DIR/<data>_<predictor>_<config>.json (the runs) and
OUT_DIR/oracle_bound.json. --quick runs two grid points on seq_hotel and one
CITR clip (CI's check that the script works). --wide adds eight points that
vary, one at a time around the defaults, what the grid keeps fixed (horizon,
escape rate, event duration, lateral growth).
"""

import itertools
import json
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
from select_real import LOCATIONS, add, arguments, counts, counts_all, iou, run  # noqa: E402

VARIANTS = ["plain", "hysteresis"]
# The defaults of [risk], which every grid includes.
DEFAULT = "thr0.02_g0.5_s0.25"


def grid(quick):
    """(name, pedrisk.toml text): risk threshold × growth (default, slow) × σ0."""
    out = []
    growths = [("g0.5", 0.5, 0.05), ("g0.1", 0.1, 0.0)]
    for thr, (g, lon, base), s0 in itertools.product([0.01, 0.02, 0.035, 0.05], growths, [0.25, 0.15]):
        name = f"thr{thr}_{g}_s{s0}"
        text = f"[risk]\nthreshold = {thr}\ngrowth_lon = {lon}\ngrowth_base_mps = {base}\nsigma0_m = {s0}\n"
        out.append((name, text))
    if quick:
        return [out[4], out[1]]
    if "--wide" in sys.argv:
        # One parameter at a time around the defaults, the ones the grid keeps fixed.
        for key, value in [
            ("horizon_s", 2.0),
            ("horizon_s", 4.0),
            ("escape_rate_hz", 0.2),
            ("escape_rate_hz", 1.0),
            ("event_duration_s", 0.5),
            ("event_duration_s", 2.0),
            ("growth_lat", 0.0),
            ("growth_lat", 0.2),
        ]:
            out.append((f"thr0.02_{key}{value}", f"[risk]\nthreshold = 0.02\n{key} = {value}\n"))
    return out


def pooled(loc, n, locations, mv):
    return iou(tuple(sum(loc[n][L][mv][k] for L in locations) for k in range(3)))


def main():
    binary, out, quick, ped = arguments(__doc__)
    locations = {"HOTEL": ["seq_hotel"]} if quick else LOCATIONS
    eth_files = [os.path.join(ped, s + ".csv") for stems in locations.values() for s in stems]
    citr = os.path.join(ped, "citr", "front_interaction_01.csv") if quick else os.path.join(ped, "citr")
    configs = grid(quick)
    names = [n for n, _ in configs]
    result = {}
    print("clean states, Risk IoU %: ETH/UCY pooled over held-out locations | in-sample best | CITR held out")
    print(f"{'predictor':9} {'variant':10} | ETH/UCY held out | in-sample best | default point | CITR held out")
    for oracle in [False, True]:
        tag, extra = ("oracle", ["--oracle-paths"]) if oracle else ("linear", [])
        eth = {n: run(binary, out, f"eth_{tag}", n, t, eth_files, 0.0, extra) for n, t in configs}
        cit = {n: run(binary, out, f"citr_{tag}", n, t, [citr], 0.0, extra) for n, t in configs}
        loc = {
            n: {
                L: {
                    mv: tuple(sum(counts(eth[n], s)[mv][k] for s in stems) for k in range(3))
                    for mv in [("risk", v) for v in VARIANTS]
                }
                for L, stems in locations.items()
            }
            for n in names
        }
        for variant in VARIANTS:
            mv = ("risk", variant)
            held, chosen = (0, 0, 0), {}
            for L in locations:
                train = [M for M in locations if M != L] or [L]
                best = max(names, key=lambda n: (pooled(loc, n, train, mv), -names.index(n)))
                chosen[L] = best
                held = add(held, loc[best][L][mv])
            best_all = max(names, key=lambda n: (pooled(loc, n, locations, mv), -names.index(n)))
            r = {
                "eth_ucy_held_out_iou": iou(held),
                "eth_ucy_in_sample_best_iou": pooled(loc, best_all, locations, mv),
                "eth_ucy_default_iou": pooled(loc, DEFAULT, locations, mv),
                "chosen_per_fold": chosen,
                "citr_config": best_all,
                "citr_iou": iou(counts_all(cit[best_all], mv)),
            }
            result[f"{tag}/{variant}"] = r
            print(
                f"{tag:9} {variant:10} | {100 * r['eth_ucy_held_out_iou']:16.2f} |"
                f" {100 * r['eth_ucy_in_sample_best_iou']:14.2f} | {100 * r['eth_ucy_default_iou']:13.2f} |"
                f" {100 * r['citr_iou']:13.2f}   folds {chosen}"
            )
    with open(os.path.join(out, "oracle_bound.json"), "w") as f:
        json.dump(result, f, indent=1, sort_keys=True)


if __name__ == "__main__":
    main()
