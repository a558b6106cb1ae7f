#!/usr/bin/env python3
"""One Table I row over several seeds: the mean, spread and range of each cell.

A single seed cannot tell two settings apart where the particle filter's own
random draws move experiment 5's Hyst+JPDAF block by two points
(docs/perception.md), so the perception issue's targets are read as means over
seeds. This runs `pedrisk evaluate` once per seed with everything else fixed,
reads each run's table (`--table-json`), and prints per row and cell the
per-seed IoU, their mean, standard deviation (n − 1), min and max, which
method leads each block on the mean, and at how many seeds the risk model is
ahead of TTC in that block. It writes OUT/spread.json and keeps each seed's
config and table in OUT/seed_K/.

    python3 scripts/seed_spread.py BIN OUT [--experiment 5] [--seeds 0-4]
        [--config FILE] [--vary particle|run|both] [-- EVALUATE ARGS...]

`--vary particle` (the default) sets `perception.particle.seed` in the config
(the Hyst+JPDAF block's draws; the scenes, their sensor noise and the other
blocks stay the same); `--vary run` passes `--seed K` to `evaluate` instead
(the run's draws: sensor noise, sampling; the particle filter keeps its own
seed); `--vary both` does both, so that seed K changes every random draw
(seed 0 is then the default table). The
config is `pedrisk config --check FILE` (defaults filled in) with that one
key changed, so a config that sets the seed itself is overridden. Arguments
after `--` go to `evaluate` as they are (for example
`-- --scene-file DIR` or `-- --scene head_on`).
"""
import argparse
import json
import math
import os
import subprocess
import sys

METHODS = ("risk", "ttc", "distance")
VARIANTS = ("plain", "hysteresis", "jpdaf")


def parse_seeds(text):
    """'0-4' or '0,2,7' or '3' as a list of distinct non-negative ints, in order."""
    seeds = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if "-" in part:
            lo, hi = part.split("-", 1)
            lo, hi = int(lo), int(hi)
            if hi < lo:
                raise ValueError(f"seed range {part!r} runs backwards")
            seeds.extend(range(lo, hi + 1))
        else:
            seeds.append(int(part))
    if not seeds or any(s < 0 for s in seeds):
        raise ValueError(f"no seeds, or a negative one, in {text!r}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"a seed repeats in {text!r}")
    return seeds


def with_particle_seed(config_text, seed):
    """The full config (as `config --check` prints it) with `seed` in
    `[perception.particle]` set to `seed`; the one line is replaced in place."""
    out, section, done = [], None, False
    for line in config_text.splitlines():
        stripped = line.strip()
        if stripped.startswith("["):
            section = stripped.strip("[]").strip()
        elif section == "perception.particle" and stripped.split("=", 1)[0].strip() == "seed":
            line, done = f"seed = {seed}", True
        out.append(line)
    if not done:
        raise ValueError("the config has no seed in [perception.particle]")
    return "\n".join(out) + "\n"


def cells(table):
    """{row label: {(method, variant): IoU %}} of an `evaluate --table-json` table
    (cells with no frames at all are left out)."""
    rows = {}
    for row in table["rows"]:
        got = {}
        for s in row["scores"]:
            union = s["tp"] + s["fp"] + s["fn"]
            if union:
                got[(s["method"], s["variant"])] = 100.0 * s["tp"] / union
        rows[row["label"]] = got
    return rows


def spread(values):
    n = len(values)
    mean = sum(values) / n
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else 0.0
    return {"mean": mean, "sd": sd, "min": min(values), "max": max(values)}


def aggregate(per_seed):
    """per_seed: [(seed, cells(table))]. Per row: each cell's values by seed and
    their spread; per variant the method leading on the mean and the seeds at
    which risk is ahead of TTC."""
    result = {}
    for label in per_seed[0][1]:
        row = {"cells": {}, "blocks": {}}
        for m in METHODS:
            for v in VARIANTS:
                vals = [c[label].get((m, v)) for _, c in per_seed]
                if any(x is None for x in vals):
                    continue
                row["cells"][f"{m}/{v}"] = {"values": vals, **spread(vals)}
        for v in VARIANTS:
            means = {m: row["cells"][f"{m}/{v}"]["mean"] for m in METHODS if f"{m}/{v}" in row["cells"]}
            if not means:
                continue
            block = {"best_on_mean": max(means, key=means.get)}
            if "risk" in means and "ttc" in means:
                r, t = row["cells"][f"risk/{v}"]["values"], row["cells"][f"ttc/{v}"]["values"]
                block["risk_ahead_of_ttc_at"] = sum(a > b for a, b in zip(r, t))
            row["blocks"][v] = block
        result[label] = row
    return result


def print_report(seeds, result, out=sys.stdout):
    print(f"seeds {', '.join(map(str, seeds))}; IoU %: mean ± sd [min–max]", file=out)
    for label, row in result.items():
        print(f"\n{label}", file=out)
        for v in VARIANTS:
            if v not in row["blocks"]:
                continue
            block = row["blocks"][v]
            parts = []
            for m in METHODS:
                c = row["cells"].get(f"{m}/{v}")
                if c:
                    star = "*" if block["best_on_mean"] == m else " "
                    parts.append(f"{m} {c['mean']:6.2f}{star}± {c['sd']:4.2f} [{c['min']:.2f}–{c['max']:.2f}]")
            ahead = block.get("risk_ahead_of_ttc_at")
            tail = f"   risk ahead of TTC at {ahead} of {len(seeds)}" if ahead is not None else ""
            print(f"  {v:10s} " + "   ".join(parts) + tail, file=out)


def main():
    argv = sys.argv[1:]
    extra = []
    if "--" in argv:
        k = argv.index("--")
        argv, extra = argv[:k], argv[k + 1:]
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("pedrisk", help="the pedrisk binary")
    ap.add_argument("out", help="a new or empty directory for the runs and spread.json")
    ap.add_argument("--experiment", default="5", help="evaluate's --experiment (default 5)")
    ap.add_argument("--seeds", default="0-4", help="seeds: 0-4, or 0,2,7 (default 0-4)")
    ap.add_argument("--config", help="the config the seeds vary (default: the defaults)")
    ap.add_argument("--vary", choices=("particle", "run", "both"), default="particle",
                    help="particle: perception.particle.seed; run: evaluate's --seed; both (default particle)")
    args = ap.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
    except ValueError as e:
        sys.exit(f"seed_spread: {e}")
    if os.path.exists(args.out) and os.listdir(args.out):
        sys.exit(f"seed_spread: {args.out} is not empty")
    os.makedirs(args.out, exist_ok=True)
    source = args.config
    if not source:
        # The defaults, as an empty config file filled in.
        source = os.path.join(args.out, "defaults.toml")
        open(source, "w").close()
    base = subprocess.run([args.pedrisk, "config", "--check", source], check=True, capture_output=True,
                          text=True).stdout
    per_seed = []
    for seed in seeds:
        d = os.path.join(args.out, f"seed_{seed}")
        os.makedirs(d)
        cfg = os.path.join(d, "config.toml")
        with open(cfg, "w") as f:
            f.write(base if args.vary == "run" else with_particle_seed(base, seed))
        table = os.path.join(d, "table.json")
        cmd = [args.pedrisk, "evaluate", "--experiment", args.experiment, "--config", cfg, "--table-json", table]
        if args.vary != "particle":
            cmd += ["--seed", str(seed)]
        cmd += extra
        print(f"seed_spread: seed {seed}: {' '.join(cmd)}", file=sys.stderr)
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        with open(table) as f:
            per_seed.append((seed, cells(json.load(f))))
    result = aggregate(per_seed)
    print_report(seeds, result)
    # Written whole or not at all: a temporary renamed into place.
    path = os.path.join(args.out, "spread.json")
    with open(path + ".tmp", "w") as f:
        json.dump({"seeds": seeds, "vary": args.vary, "experiment": args.experiment,
                   "config": args.config, "evaluate_args": extra, "rows": result}, f, indent=1)
    os.replace(path + ".tmp", path)


if __name__ == "__main__":
    main()
