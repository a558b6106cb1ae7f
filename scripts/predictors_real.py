#!/usr/bin/env python3
"""The risk model's path predictors (`[risk] predictor`) on real motion,
held out by location.

For each location L of ETH, HOTEL, UNIV (students001 + students003) and ZARA
(zara01 + zara02), the learned predictor is fitted on the three other
locations only (`pedrisk predict --save-model`), and L's files are evaluated
with it; the held-out counts of the four folds are pooled. The linear and
turn predictors have nothing fitted on ETH/UCY (the turn damping γ = 0 is
what `pedrisk predict` chooses on every fold), so they run once over all
files. CITR is held out whole: its learned model is fitted on all of
ETH/UCY. Every run goes through the device's tracker (σ = 0.1 m, seed 0,
Kalman pass) and on clean states. `students003_sgan` (the same people as
`students003`) is not used.

    python3 scripts/predictors_real.py target/release/pedrisk OUT_DIR [--config BASE.toml] [--quick]
        [--predictors linear,turn,learned,neighbours]

`neighbours` is the learned predictor that also reads the two nearest
neighbours (`predict --save-model --neighbours`); through the tracker those
are the other tracks and the wearer. `relative` and `relative_neighbours`
are the same two fitted on paths relative to each wearer (`--relative`).

BASE.toml's parameters are kept and only `[risk] predictor` changes (for
example assets/config/real_motion.toml, the held-out choice of
scripts/select_real.py). --quick runs ZARA and CITR's front_interaction_01
only, for CI's check that the script works. Writes OUT_DIR/predictors.json
and prints the table (IoU %, Risk plain and hysteresis, TTC beside it).
"""

import json
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import select_real  # noqa: E402  (the same runs, cached the same way)

LOCATIONS = select_real.LOCATIONS
PREDICTORS = ["linear", "turn", "learned", "neighbours", "relative", "relative_neighbours"]
# The learned kinds and the `predict --save-model` flags that fit them.
LEARNED = {"learned": [], "neighbours": ["--neighbours"], "relative": ["--relative"],
           "relative_neighbours": ["--relative", "--neighbours"]}


def with_predictor(base, predictor, model):
    """BASE's text with `[risk] predictor` (and the model file) set."""
    keys = f'predictor = "{predictor}"\nturn_damping = 0.0\n'
    lines = base.splitlines()
    if any(l.strip() == "[risk]" for l in lines):
        out = []
        for l in lines:
            out.append(l)
            if l.strip() == "[risk]":
                out.append(keys.rstrip("\n"))
        text = "\n".join(out) + "\n"
    else:
        text = base + f"\n[risk]\n{keys}"
    if model:
        text += f'\n[predictor]\nmodel = "{os.path.abspath(model)}"\n'
    return text


def evaluate(binary, out, name, text, files, noise):
    """One `pedrisk evaluate` run's table (cached in OUT_DIR), as select_real.py runs it."""
    return select_real.run(binary, out, "run", name, text, files, noise)


def fit(binary, out, name, files, kind):
    """The learned model of `kind` (a key of LEARNED) fitted on `files`."""
    path = os.path.join(out, f"model_{name}{'' if kind == 'learned' else '_' + kind}.json")
    if not os.path.exists(path):
        subprocess.run([binary, "predict", "--trajectories", *files, "--save-model", path, *LEARNED[kind]],
                       check=True, stdout=subprocess.DEVNULL)
    return path


def fold_models(binary, out, ped, kind, locations=LOCATIONS, citr=True):
    """Location of `locations` -> the learned model of `kind` fitted on the
    other ETH/UCY locations, and with `citr` "CITR" -> the one fitted on all
    of them."""
    csv = lambda stems: [os.path.join(ped, s + ".csv") for s in stems]
    models = {L: fit(binary, out, L, csv([s for M, st in LOCATIONS.items() if M != L for s in st]), kind)
              for L in locations}
    if citr:
        models["CITR"] = fit(binary, out, "all_eth_ucy", csv([s for st in LOCATIONS.values() for s in st]), kind)
    return models


def row_counts(table, stem):
    """(method, variant) -> [tp, fp, fn] of file `stem`'s row, or of the pooled row."""
    rows = [r for r in table["rows"] if r["label"].startswith(f"1 {stem} (")]
    if not rows:
        rows = [r for r in table["rows"] if "pooled" in r["label"]] or table["rows"]
        rows = rows[-1:]
    return {(s["method"], s["variant"]): [s["tp"], s["fp"], s["fn"]] for s in rows[0]["scores"]}


def pooled(tables_and_stems):
    total = {}
    for table, stem in tables_and_stems:
        for mv, c in row_counts(table, stem).items():
            t = total.setdefault(mv, [0, 0, 0])
            for k in range(3):
                t[k] += c[k]
    return total


def iou(c):
    tp, fp, fn = c
    return 100.0 * tp / (tp + fp + fn) if tp + fp + fn else 0.0


def main():
    flags_with_value = {"--config", "--predictors"}
    args = [a for i, a in enumerate(sys.argv[1:], 1) if not a.startswith("--") and sys.argv[i - 1] not in flags_with_value]
    if len(args) < 2:
        raise SystemExit(__doc__)
    binary, out = args[0], args[1]
    quick = "--quick" in sys.argv
    predictors = PREDICTORS
    if "--predictors" in sys.argv:
        predictors = sys.argv[sys.argv.index("--predictors") + 1].split(",")
        unknown = [p for p in predictors if p not in PREDICTORS]
        if unknown:
            raise SystemExit(f"predictors_real: unknown predictors {unknown} (known: {PREDICTORS})")
    base = ""
    if "--config" in sys.argv:
        with open(sys.argv[sys.argv.index("--config") + 1]) as f:
            base = f.read()
    data = os.environ.get("PEDRISK_DATA", os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data"))
    ped = os.path.join(data, "pedestrians")
    os.makedirs(out, exist_ok=True)
    locations = {"ZARA": LOCATIONS["ZARA"]} if quick else LOCATIONS
    csv = lambda stems: [os.path.join(ped, s + ".csv") for s in stems]
    all_eth = [s for stems in LOCATIONS.values() for s in stems]
    citr = [os.path.join(ped, "citr", "front_interaction_01.csv")] if quick else [os.path.join(ped, "citr")]
    models = {}
    for kind in LEARNED:
        if kind not in predictors:
            continue
        models[kind] = fold_models(binary, out, ped, kind, locations, citr=not quick)
        if quick:
            models[kind]["CITR"] = models[kind]["ZARA"]
    result = {}
    for condition, noise in [("noisy", 0.1), ("clean", 0.0)]:
        result[condition] = {}
        for p in predictors:
            if p in models:
                eth = [
                    (evaluate(binary, out, f"{condition}_{p}_{L}", with_predictor(base, "learned", models[p][L]),
                              csv(st), noise), s)
                    for L, st in locations.items()
                    for s in st
                ]
            else:
                stems = [s for st in locations.values() for s in st]
                t = evaluate(binary, out, f"{condition}_{p}_eth", with_predictor(base, p, None), csv(stems), noise)
                eth = [(t, s) for s in stems]
            model = models[p]["CITR"] if p in models else None
            c = evaluate(binary, out, f"{condition}_{p}_citr", with_predictor(base, "learned" if model else p, model),
                         citr, noise)
            result[condition][p] = {"eth_ucy": pooled(eth), "citr": pooled([(c, "")])}
    print("IoU %, held out (learned: fitted on the other locations; CITR: on all of ETH/UCY)")
    print(f"{'condition':9} | {'predictor':19} | ETH/UCY Risk plain | Risk hyst | TTC hyst | CITR Risk plain | Risk hyst | TTC hyst")
    for condition, per in result.items():
        for p, r in per.items():
            e, c = r["eth_ucy"], r["citr"]
            print(
                f"{condition:9} | {p:19} | {iou(e[('risk', 'plain')]):18.2f} | {iou(e[('risk', 'hysteresis')]):9.2f} |"
                f" {iou(e[('ttc', 'hysteresis')]):8.2f} | {iou(c[('risk', 'plain')]):15.2f} |"
                f" {iou(c[('risk', 'hysteresis')]):9.2f} | {iou(c[('ttc', 'hysteresis')]):8.2f}"
            )
    serial = {
        cond: {p: {k: {"/".join(mv): v for mv, v in d.items()} for k, d in r.items()} for p, r in per.items()}
        for cond, per in result.items()
    }
    with open(os.path.join(out, "predictors.json"), "w") as f:
        json.dump(serial, f, indent=1, sort_keys=True)


if __name__ == "__main__":
    main()
