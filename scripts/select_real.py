#!/usr/bin/env python3
"""Choose the methods' parameters on real motion without looking at the data
they are reported on: leave one location out over ETH/UCY.

For every configuration of a small fixed grid, `pedrisk evaluate` runs each
ETH/UCY file (and CITR) through the device's tracker (σ = 0.1 m, seed 0) and
on clean states, and writes its counts (`--table-json`). Then, for each
method and variant on its own, and for each location L of ETH, HOTEL, UNIV
(students001 + students003) and ZARA (zara01 + zara02): the configuration
with the best pooled IoU on the three other locations is chosen, and its
counts on L are kept. The held-out counts of the four folds are pooled: that
is the number reported, and no choice has seen the data it scores. CITR is
held out as a whole: its configuration is the one chosen on all four
ETH/UCY locations. `students003_sgan` holds the same pedestrians as
`students003` and is not used.

    python3 scripts/select_real.py target/release/pedrisk OUT_DIR [--quick] [--grid release]

writes OUT_DIR/<condition>_<config>.json (the runs), OUT_DIR/selection.json
and prints the tables. --quick runs two configurations, through the tracker
only, with one CITR clip (for CI's check that the script works);
docs/evaluation.md's numbers come from the full grid. `--grid release` runs
the grid of the release distance instead (`[hysteresis] release_m` 0, 1.5,
2 m × uncertainty fixed / track × five (risk threshold, TTC time threshold)
pairs, the counts at their defaults; and the same with the risk horizon at
2 s instead of 3, R at 0 or 2 m). `--grid focused` runs the part of the
release grid that its folds chose from on 2026-12-18 (uncertainty track, R 0
or 2 m, horizon 3 or 2 s, risk threshold 0.035, 0.05 or 0.075 with the TTC
time threshold at 3 s: 12 points): a grid informed by an earlier run on the
same data, so its held-out numbers are a little optimistic, which the docs
say where they use it.

`--predictor KIND` (learned, neighbours, relative, relative_neighbours: the
kinds of scripts/predictors_real.py) runs every configuration with the
learned predictor of that kind, held out too: for the fold of location L
the model is fitted on the three other locations (`pedrisk predict
--save-model`), and both the choice (on those three) and L's counts come
from runs with that model; CITR's model is fitted on all of ETH/UCY. So each
configuration runs four times over ETH/UCY. Through the tracker only (the
clean states are not run).

`--entry M` adds `[hysteresis] entry_m = M` to every configuration: the
release distance then holds only a warning whose object has come within
M m since it went on (at 1 m, the ideal warning's own rule).
"""

import itertools
import json
import os
import subprocess
import sys

LOCATIONS = {
    "ETH": ["seq_eth"],
    "HOTEL": ["seq_hotel"],
    "UNIV": ["students001", "students003"],
    "ZARA": ["zara01", "zara02"],
}
METHODS = ["risk", "ttc", "distance"]
VARIANTS = ["plain", "hysteresis"]


def release_grid():
    """`--grid release`: (name, pedrisk.toml text) with the release distance."""
    out = []
    pairs = [(0.02, 3.5), (0.035, 3.0), (0.05, 3.0), (0.075, 3.0), (0.1, 3.0)]
    # The risk model's horizon too (2 s is what the clean oracle grid chose),
    # with R at 0 or 2 m only.
    horizons = [(3.0, [0.0, 1.5, 2.0]), (2.0, [0.0, 2.0])]
    for horizon, rels in horizons:
        for unc, (thr, ttc_t), rel in itertools.product(["fixed", "track"], pairs, rels):
            name = f"{unc}_thr{thr}_ttc{ttc_t}_rel{rel}" + ("" if horizon == 3.0 else f"_h{horizon}")
            text = (
                f'[risk]\nthreshold = {thr}\nuncertainty = "{unc}"\nhorizon_s = {horizon}\n'
                f"[ttc]\ntime_threshold_s = {ttc_t}\n[hysteresis]\nrelease_m = {rel}\n"
            )
            out.append((name, text))
    return out


def focused_grid():
    """`--grid focused`: the release grid's points with track covariance,
    R 0 or 2 m and the three middle thresholds (see the docstring)."""
    keep = lambda name: (name.startswith("track_") and any(f"_thr{t}_" in name for t in (0.035, 0.05, 0.075))
                         and ("_rel0.0" in name or "_rel2.0" in name))
    return [(n, t) for n, t in release_grid() if keep(n)]


def option(flag):
    """The value after `flag` on the command line, or None."""
    return sys.argv[sys.argv.index(flag) + 1] if flag in sys.argv[:-1] else None


def with_entry(configs, entry):
    """`--entry M`: every configuration with `[hysteresis] entry_m = M` (the
    release distance holds only warnings whose object came within M m),
    named apart so that runs cached without it are not taken for it."""
    if entry is None:
        return configs
    float(entry)  # a number, or the script stops here
    out = []
    for name, text in configs:
        if "[hysteresis]\n" in text:
            text = text.replace("[hysteresis]\n", f"[hysteresis]\nentry_m = {entry}\n")
        else:
            text += f"[hysteresis]\nentry_m = {entry}\n"
        out.append((f"{name}_entry{entry}", text))
    return out


def grid(quick):
    """The configurations: (name, pedrisk.toml text)."""
    return with_entry(grid_points(quick), option("--entry"))


def grid_points(quick):
    """The configurations of `--grid` (see the docstring)."""
    which = option("--grid")
    if which == "focused":
        return focused_grid()[:2] if quick else focused_grid()
    if which == "release":
        return release_grid()[:2] if quick else release_grid()
    if which is not None:
        raise SystemExit(f"select_real: unknown --grid {which} (known: release, focused)")
    out = []
    combos = itertools.product(["fixed", "track"], [1, 2], [4, 8], [(0.02, 3.5), (0.035, 3.0)])
    for unc, on, off, (thr, ttc_t) in combos:
        name = f"{unc}_on{on}_off{off}_thr{thr}"
        text = (
            f'[risk]\nthreshold = {thr}\nuncertainty = "{unc}"\nsampling = "left"\n'
            f"[ttc]\ntime_threshold_s = {ttc_t}\n"
            f"[hysteresis.risk]\non_frames = {on}\noff_frames = {off}\n"
            f"[hysteresis.ttc]\non_frames = {on}\noff_frames = {off}\n"
        )
        out.append((name, text))
    if quick:
        out = [out[0], out[-1]]
    return out


def counts(table, stem):
    """(method, variant) -> (tp, fp, fn) of the row of file `stem`."""
    for row in table["rows"]:
        if row["label"].startswith(f"1 {stem} ("):
            return {(s["method"], s["variant"]): (s["tp"], s["fp"], s["fn"]) for s in row["scores"]}
    raise SystemExit(f"no row for {stem}")


def location_counts(table):
    """Location -> (method, variant) -> counts of one run, its files summed."""
    return {
        L: {
            mv: tuple(sum(counts(table, s)[mv][k] for s in stems) for k in range(3))
            for mv in itertools.product(METHODS, VARIANTS)
        }
        for L, stems in LOCATIONS.items()
    }


def iou(c):
    tp, fp, fn = c
    return tp / (tp + fp + fn) if tp + fp + fn else 0.0


def add(a, b):
    return tuple(x + y for x, y in zip(a, b))


def run(binary, out, condition, name, text, files, noise, extra=()):
    """The table of one `pedrisk evaluate` run (cached in OUT_DIR)."""
    path = os.path.join(out, f"{condition}_{name}.json")
    if not os.path.exists(path):
        cfg = os.path.join(out, f"{name}.toml")
        with open(cfg, "w") as f:
            f.write(text)
        cmd = [binary, "evaluate", "--config", cfg, "--no-jpdaf", "--seed", "0", "--table-json", path + ".tmp"]
        cmd += ["--noise-sigma", str(noise), "--trajectories", *files, *extra]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        os.replace(path + ".tmp", path)
    with open(path) as f:
        return json.load(f)


def arguments(doc):
    """(binary, out_dir, quick, pedestrians_dir) from the command line of a
    script of this kind; makes out_dir."""
    if len(sys.argv) < 3 or sys.argv[1].startswith("--") or sys.argv[2].startswith("--"):
        raise SystemExit(doc)
    binary, out = sys.argv[1], sys.argv[2]
    data = os.environ.get("PEDRISK_DATA", os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data"))
    os.makedirs(out, exist_ok=True)
    return binary, out, "--quick" in sys.argv, os.path.join(data, "pedestrians")


def main():
    binary, out, quick, ped = arguments(__doc__)
    eth_files = [os.path.join(ped, s + ".csv") for stems in LOCATIONS.values() for s in stems]
    citr = os.path.join(ped, "citr")
    if quick:
        citr = os.path.join(citr, "front_interaction_01.csv")
    configs = grid(quick)
    kind = option("--predictor")
    models = fold_models(binary, out, ped, kind) if kind else None
    result = {}
    conditions = [("noisy", 0.1)] + ([] if quick or kind else [("clean", 0.0)])
    for condition, noise in conditions:
        # Per config and fold: location -> (method, variant) -> counts, from
        # the fold's run (the same run for every fold without a predictor).
        if models:
            fold_loc = {n: {F: location_counts(run(binary, out, f"eth_{condition}_{kind}_{F}", n,
                                                   with_model(t, models[F]), eth_files, noise))
                            for F in LOCATIONS} for n, t in configs}
            cit = {n: run(binary, out, f"citr_{condition}_{kind}", n, with_model(t, models["CITR"]), [citr], noise)
                   for n, t in configs}
        else:
            one = {n: location_counts(run(binary, out, f"eth_{condition}", n, t, eth_files, noise)) for n, t in configs}
            fold_loc = {n: {F: one[n] for F in LOCATIONS} for n, _ in configs}
            cit = {n: run(binary, out, f"citr_{condition}", n, t, [citr], noise) for n, t in configs}
        names = [n for n, _ in configs]
        suffix = "" if option("--entry") is None else f"_entry{option('--entry')}"
        defaults = [n + suffix for n in ("fixed_on2_off8_thr0.02", "fixed_thr0.02_ttc3.5_rel0.0") if n + suffix in names]
        default = names.index(defaults[0]) if defaults else 0
        table = {}
        for mv in itertools.product(METHODS, VARIANTS):
            held = (0, 0, 0)
            chosen = {}
            for L in LOCATIONS:
                train = [M for M in LOCATIONS if M != L]
                score = lambda n: iou(
                    (lambda cs: tuple(sum(c[k] for c in cs) for k in range(3)))([fold_loc[n][L][M][mv] for M in train])
                )
                best = max(names, key=lambda n: (score(n), -names.index(n)))
                chosen[L] = best
                held = add(held, fold_loc[best][L][L][mv])
            # All of ETH/UCY, for CITR's choice and the default's row: each
            # location from its own fold's run (with a predictor, its
            # held-out model).
            all_eth = lambda n: iou(
                (lambda cs: tuple(sum(c[k] for c in cs) for k in range(3)))([fold_loc[n][M][M][mv] for M in LOCATIONS])
            )
            best_all = max(names, key=lambda n: (all_eth(n), -names.index(n)))
            citr_counts = counts_all(cit[best_all], mv)
            table["/".join(mv)] = {
                "eth_ucy_held_out_iou": iou(held),
                "eth_ucy_default_iou": all_eth(names[default]),
                "chosen_per_fold": chosen,
                "citr_config": best_all,
                "citr_iou": iou(citr_counts),
                "citr_default_iou": iou(counts_all(cit[names[default]], mv)),
            }
        result[condition] = table
        print(f"\n{condition} (σ = {noise} m), IoU %: ETH/UCY pooled over held-out locations | CITR held out")
        print(f"{'method/variant':22} | ETH/UCY held out | default grid point | CITR held out | CITR default")
        for key, r in table.items():
            print(
                f"{key:22} | {100 * r['eth_ucy_held_out_iou']:16.2f} | {100 * r['eth_ucy_default_iou']:18.2f} |"
                f" {100 * r['citr_iou']:13.2f} | {100 * r['citr_default_iou']:12.2f}"
            )
        for key, r in table.items():
            print(f"  {key}: folds {r['chosen_per_fold']}, CITR {r['citr_config']}")
    with open(os.path.join(out, "selection.json"), "w") as f:
        json.dump(result, f, indent=1, sort_keys=True)


def fold_models(binary, out, ped, kind):
    """Location (and "CITR") -> the learned model of `kind` fitted without it."""
    import predictors_real  # the same fitting and model files

    if kind not in predictors_real.LEARNED:
        raise SystemExit(f"select_real: unknown --predictor {kind} (known: {', '.join(predictors_real.LEARNED)})")
    return predictors_real.fold_models(binary, out, ped, kind)


def with_model(text, model):
    """A grid point's config with `[risk] predictor = "learned"` and its model."""
    import predictors_real

    return predictors_real.with_predictor(text, "learned", model)


def counts_all(table, mv):
    """The pooled row's counts of a run (the last 'pooled' row, or its only row)."""
    rows = [r for r in table["rows"] if "pooled" in r["label"]] or table["rows"]
    s = {(x["method"], x["variant"]): (x["tp"], x["fp"], x["fn"]) for x in rows[-1]["scores"]}
    return s[mv]


if __name__ == "__main__":
    main()
