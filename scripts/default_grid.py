#!/usr/bin/env python3
"""Re-runs the coarse grid that chose each method's default parameters.

For one method at a time, every point of the grid below is one
`pedrisk evaluate --config FILE` run on the built-in scenes; the points are
ranked by that method's IoU with hysteresis. The defaults in
components/src/params.rs are the best points with N_on = 2.

    cargo build --release && python3 scripts/default_grid.py risk
"""
import concurrent.futures as cf
import itertools
import os
import subprocess
import sys
import tempfile

BIN = os.path.join(os.path.dirname(__file__), "..", "target", "release", "pedrisk")
GRIDS = {
    "risk": dict(threshold=[0.02, 0.03, 0.04, 0.06], sigma0_m=[0.25, 0.3, 0.35], escape_rate_hz=[0.1, 0.25, 0.5],
                 event_duration_s=[1.0], horizon_s=[3.0, 3.5], growth_lon=[0.3, 0.5], growth_base_mps=[0.05],
                 on_frames=[1, 2], off_frames=[8, 12, 16]),
    "ttc": dict(distance_threshold_m=[0.8, 1.0, 1.2, 1.4], time_threshold_s=[2.5, 3.0, 3.5, 4.0],
                on_frames=[1, 2], off_frames=[8, 12, 16]),
    "distance": dict(threshold_m=[2.5, 3.0, 3.5, 4.0, 4.5], fov_deg=[170.0], on_frames=[1, 2], off_frames=[8, 12, 16]),
}
COLUMN = {"risk": 0, "ttc": 1, "distance": 2}


def run(method, keys, values):
    point = dict(zip(keys, values))
    counts = {k: point.pop(k) for k in ("on_frames", "off_frames")}
    with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as f:
        f.write(f"[{method}]\n" + "".join(f"{k} = {v}\n" for k, v in point.items()))
        if method == "risk":
            f.write(f"user_sigma0_m = {point['sigma0_m']}\n")
        f.write(f"[hysteresis.{method}]\n" + "".join(f"{k} = {v}\n" for k, v in counts.items()))
        path = f.name
    try:
        out = subprocess.run([BIN, "evaluate", "--experiment", "1", "--config", path, "--threads", "1"],
                             capture_output=True, text=True, check=True).stdout.splitlines()
    finally:
        os.remove(path)
    row = next(line for line in out if line.startswith("1 "))
    cells = [c.strip() for c in row.split("|")]
    plain = float(cells[1].split()[COLUMN[method]].rstrip("*"))
    hyst = float(cells[2].split()[COLUMN[method]].rstrip("*"))
    point.update(counts)
    return hyst, plain, point


def main():
    method = sys.argv[1] if len(sys.argv) > 1 else "risk"
    grid = GRIDS[method]
    keys = list(grid)
    with cf.ThreadPoolExecutor(os.cpu_count() or 1) as ex:
        results = list(ex.map(lambda v: run(method, keys, v), itertools.product(*grid.values())))
    results.sort(key=lambda r: -r[0])
    print("hysteresis IoU %, plain IoU %, parameters")
    for r in results[:10]:
        print(r)
    print("best with N_on = 2:", next(r for r in results if r[2]["on_frames"] == 2))


if __name__ == "__main__":
    main()
