#!/usr/bin/env python3
"""Throughput of one batch three ways: one process, a Dask LocalCluster of
two single-threaded workers, and the CLI sharded two ways (two processes
at once, then `pedrisk merge`). Prints wall time, files/s and the
per-worker rate side by side, checks that all three give the same
table.json, and writes the numbers as JSON.

    scripts/bench_scale.py [--recordings N] [--single-pass] [--json FILE]

On this project's 2 vCPUs (which behave like about one core) the honest
speed-up of any two-way split is near 1x: what scales is the per-worker
rate, which a cluster multiplies by its worker count.
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

REPO = pathlib.Path(__file__).resolve().parents[1]
SCENES = ["side_left", "crossing_miss", "near_miss", "head_on", "side_right", "stops_short",
          "converging", "curved_paths", "crowd", "pole_in_path", "corner_turn", "overtake_behind"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recordings", type=int, default=6)
    ap.add_argument("--single-pass", action="store_true", help="skip the stabilised second pass")
    ap.add_argument("--json", type=pathlib.Path)
    ap.add_argument("--pedrisk", default=str(REPO / "target/release/pedrisk"))
    args = ap.parse_args()
    if not 1 <= args.recordings <= len(SCENES):
        ap.error(f"--recordings must be 1..{len(SCENES)}")

    import pedrisk
    import pedrisk.dask
    from dask.distributed import Client, LocalCluster

    tmp = pathlib.Path(tempfile.mkdtemp(prefix="pedrisk-bench-"))
    bags = []
    for scene in SCENES[: args.recordings]:
        out = tmp / "bags" / scene
        subprocess.run([args.pedrisk, "simulate", scene, "--out", str(out), "--no-masks"], check=True,
                       stdout=subprocess.DEVNULL)
        bags.append(str(out))
    extra = ["--single-pass"] if args.single_pass else []
    n = len(bags)
    rows = []

    t0 = time.perf_counter()
    subprocess.run([args.pedrisk, "replay", *bags, *extra, "--threads", "1", "--out", str(tmp / "one")], check=True,
                   stdout=subprocess.DEVNULL)
    one = time.perf_counter() - t0
    rows.append(("1 process, 1 thread", one, 1))
    want = (tmp / "one" / "table.json").read_text()

    t0 = time.perf_counter()
    procs = [subprocess.Popen([args.pedrisk, "replay", *bags, *extra, "--threads", "1", "--shard", f"{k}/2",
                               "--out", str(tmp / f"shard{k}")], stdout=subprocess.DEVNULL) for k in (1, 2)]
    if any(p.wait() != 0 for p in procs):
        print("a shard failed", file=sys.stderr)
        return 1
    subprocess.run([args.pedrisk, "merge", str(tmp / "shard1"), str(tmp / "shard2"), "--out", str(tmp / "merged")],
                   check=True, stdout=subprocess.DEVNULL)
    sharded = time.perf_counter() - t0
    rows.append(("CLI sharded 2 ways + merge", sharded, 2))
    same_shards = (tmp / "merged" / "table.json").read_text() == want

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        client.run(lambda: __import__("pedrisk"))  # workers import the package before the clock starts
        t0 = time.perf_counter()
        result = pedrisk.dask.replay(client, bags, single_pass=args.single_pass)
        dask_s = time.perf_counter() - t0
    rows.append(("Dask LocalCluster, 2 workers", dask_s, 2))
    same_dask = result.table_json == want

    print(f"{n} recordings{' (single pass)' if args.single_pass else ''}, {os.cpu_count()} vCPUs")
    print(f"{'how':32} {'wall s':>8} {'files/s':>8} {'per worker':>11} {'vs 1 process':>13}")
    out = []
    for how, wall, workers in rows:
        print(f"{how:32} {wall:>8.2f} {n / wall:>8.3f} {n / wall / workers:>11.3f} {one / wall:>12.2f}x")
        out.append({"how": how, "wall_s": wall, "files_per_s": n / wall, "workers": workers,
                    "per_worker_files_per_s": n / wall / workers, "speedup": one / wall})
    print(f"same table.json as one process: sharded {same_shards}, dask {same_dask}")
    if args.json:
        args.json.write_text(json.dumps({"recordings": n, "single_pass": args.single_pass, "rows": out,
                                         "same_table": same_shards and same_dask}, indent=2) + "\n")
    return 0 if same_shards and same_dask else 1


if __name__ == "__main__":
    sys.exit(main())
