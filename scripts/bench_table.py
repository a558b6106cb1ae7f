#!/usr/bin/env python3
"""Regenerates the benchmark table of docs/benchmarks.md (between <!-- bench:begin --> and
<!-- bench:end -->) and docs/results/bench.json, from one run on this machine:

* criterion: `cargo bench --bench schedule` with bevy's compute pool at 1 and
  at 2 threads (PEDRISK_POOL_THREADS), single- and multi-threaded executor,
  Kalman tracking alone and with the particle filter + JPDA;
* `pedrisk bench` on the crowd scene for the per-stage breakdown (median,
  p99), both tracker setups and both executors;
* the perception stages against Open3D: `pedrisk perceive crowd --noise
  realsense` and `scripts/check_open3d.py --pedrisk` (9 interleaved rounds:
  Open3D's voxel grid + RANSAC + DBSCAN on the same cloud, then pedrisk's
  fusion + ground + clustering of the same frame); --no-open3d leaves it out;
* with --memory, the 10-minute run (benches/data/ten_minutes.toml) and its
  resident memory (about 5 minutes more).

Usage: python3 scripts/bench_table.py [--readme docs/benchmarks.md] [--memory] [--no-open3d]
"""
import argparse
import datetime
import glob
import json
import os
import platform
import subprocess
import sys
import tempfile

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(cmd, env=None):
    print("+", " ".join(cmd), file=sys.stderr)
    subprocess.run(cmd, cwd=root, check=True, env={**os.environ, **(env or {})})


def criterion_median_us(full_id):
    for bench in glob.glob(os.path.join(root, "target/criterion/**/new/benchmark.json"), recursive=True):
        with open(bench) as f:
            if json.load(f).get("full_id") != full_id:
                continue
        with open(os.path.join(os.path.dirname(bench), "estimates.json")) as f:
            return json.load(f)["median"]["point_estimate"] / 1000.0
    raise SystemExit(f"bench_table: no criterion result for {full_id}")


def pedrisk_bench(args, name):
    out = os.path.join(root, "target", f"bench-{name}.json")
    run([os.path.join(root, "target/release/pedrisk"), "bench", *args, "--json", out])
    with open(out) as f:
        return json.load(f)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--readme", default=os.path.join(root, "docs", "benchmarks.md"))
    ap.add_argument("--memory", action="store_true", help="also the 10-minute memory run")
    ap.add_argument("--no-open3d", action="store_true", help="leave out the comparison with Open3D")
    a = ap.parse_args()

    run(["cargo", "build", "--release"])
    crit = {}
    for threads in (1, 2):
        run(["cargo", "bench", "--bench", "schedule", "--", "schedule/"], env={"PEDRISK_POOL_THREADS": str(threads)})
        for tracking in ("kalman", "kalman_pf_jpda"):
            crit[("multi", threads, tracking)] = criterion_median_us(f"schedule/multi_pool{threads}/{tracking}")
            if threads == 1:
                crit[("single", 1, tracking)] = criterion_median_us(f"schedule/single/{tracking}")
    run(["cargo", "bench", "--bench", "schedule", "--", "stage/"])
    warn_cue = criterion_median_us("stage/warn_and_cue_50_tracks")

    runs = {
        "single_kalman": pedrisk_bench([], "single_kalman"),
        "single_stabilise": pedrisk_bench(["--stabilise"], "single_stabilise"),
        "multi2_kalman": pedrisk_bench(["--executor", "multi", "--threads", "2"], "multi2_kalman"),
        "multi2_stabilise": pedrisk_bench(["--executor", "multi", "--threads", "2", "--stabilise"], "multi2_stabilise"),
    }
    open3d = None
    if not a.no_open3d:
        with tempfile.TemporaryDirectory() as tmp:
            out = os.path.join(tmp, "perceive")
            binary = os.path.join(root, "target/release/pedrisk")
            run([binary, "perceive", "crowd", "--noise", "realsense", "--out", out])
            run([sys.executable, os.path.join(root, "scripts/check_open3d.py"), out, "--pedrisk", binary,
                 "--repeats", "9"])
            with open(os.path.join(out, "open3d.json")) as f:
                open3d = json.load(f)
            with open(os.path.join(out, "perception.json")) as f:
                open3d["pedrisk_stages_ms"] = json.load(f)["timing_ms"]
    memory = None
    if a.memory:
        memory = pedrisk_bench(["benches/data/ten_minutes.toml", "--minutes", "10"], "ten_minutes")

    date = datetime.date.today().isoformat()
    cpus = os.cpu_count()
    lines = [
        f"Measured {date} on this machine ({cpus} vCPUs, {platform.machine()}), one run of "
        "`python3 scripts/bench_table.py" + (" --memory" if a.memory else "") + "`.",
        "",
        "**Whole schedule per frame** (criterion medians, `benches/schedule.rs`: 30 frames of the crowd "
        "scene with `realsense` noise in memory, depth frames → cue commands):",
        "",
        "| tracking | single-threaded executor | multi-threaded, pool of 1 | multi-threaded, pool of 2 |",
        "|---|---|---|---|",
    ]
    for tracking, label in (("kalman", "Kalman"), ("kalman_pf_jpda", "Kalman + particle filter/JPDA")):
        s, m1, m2 = crit[("single", 1, tracking)], crit[("multi", 1, tracking)], crit[("multi", 2, tracking)]
        lines.append(
            f"| {label} | {s / 1000:.2f} ms ({66666.7 / s:.1f}× real time) | {m1 / 1000:.2f} ms ({m1 / s:.2f}× single) "
            f"| {m2 / 1000:.2f} ms ({m2 / s:.2f}× single) |"
        )
    lines += [
        "",
        f"Warn + Cue stages alone on 50 tracks (`stage/warn_and_cue_50_tracks`): {warn_cue:.1f} µs.",
        "",
        "**Per stage** (`pedrisk bench`, the whole crowd scene, 211 frames; µs per frame, median / p99):",
        "",
        "| stage | single, Kalman | single, + PF/JPDA | multi (2), Kalman | multi (2), + PF/JPDA |",
        "|---|---|---|---|---|",
    ]
    keys = ["single_kalman", "single_stabilise", "multi2_kalman", "multi2_stabilise"]
    names = [s["stage"] for s in runs["single_kalman"]["stages"]] + ["pipeline"]

    def stage(r, n):
        return r["pipeline"] if n == "pipeline" else next(s for s in r["stages"] if s["stage"] == n)

    for n in names:
        cells = [f"{stage(runs[k], n)['median_us']:.0f} / {stage(runs[k], n)['p99_us']:.0f}" for k in keys]
        label = "**pipeline (fuse → cue)**" if n == "pipeline" else n
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append(
        "| × real time (median) | " + " | ".join(f"{runs[k]['realtime_factor']:.1f}×" for k in keys) + " |"
    )
    lines.append("| peak RSS | " + " | ".join(f"{runs[k]['rss_peak_mb']:.0f} MB" for k in keys) + " |")
    if open3d:
        st = open3d["pedrisk_stages_ms"]
        lines += [
            "",
            f"**Perception against Open3D** (`scripts/check_open3d.py --pedrisk`, crowd frame with `realsense` "
            f"noise, {open3d['points_full']} valid pixels; 9 interleaved rounds, one thread each): Open3D "
            f"{open3d['open3d_version']} voxel grid + RANSAC + DBSCAN median {open3d['open3d_one_thread_ms']:.0f} ms; "
            f"pedrisk fusion + ground + clustering median {open3d['pedrisk_ms']:.2f} ms (first run: fuse "
            f"{st['fuse']:.2f}, ground {st['ground']:.2f}, clusters {st['cluster']:.2f}); "
            f"**{open3d['ratio_one_thread']:.0f}× faster** (median of the rounds' ratios).",
        ]
        if open3d.get("stages"):
            sg = open3d["stages"]
            lines[-1] += (
                f" By stage, Open3D / pedrisk (medians of the rounds): voxel grid {sg['voxel']['open3d_ms']:.0f} / "
                f"fuse {sg['voxel']['pedrisk_ms']:.2f} ms ({sg['voxel']['ratio']:.0f}×), RANSAC "
                f"{sg['plane']['open3d_ms']:.0f} / ground {sg['plane']['pedrisk_ms']:.2f} ms "
                f"({sg['plane']['ratio']:.0f}×), DBSCAN {sg['clusters']['open3d_ms']:.0f} / clusters "
                f"{sg['clusters']['pedrisk_ms']:.2f} ms ({sg['clusters']['ratio']:.0f}×)."
            )
    if memory:
        lines += [
            "",
            f"**Memory over 10 minutes** (`pedrisk bench benches/data/ten_minutes.toml --minutes 10`, "
            f"{memory['frames']} frames, 150 people coming and going): resident "
            f"{memory['rss_after_warmup_mb']:.1f} MB after the first minute, {memory['rss_end_mb']:.1f} MB at the end, "
            f"peak {memory['rss_peak_mb']:.1f} MB (simulator included); pipeline median "
            f"{memory['pipeline']['median_us'] / 1000:.2f} ms ({memory['realtime_factor']:.1f}× real time).",
        ]
    table = "\n".join(lines)

    with open(a.readme) as f:
        text = f.read()
    begin, end = "<!-- bench:begin -->", "<!-- bench:end -->"
    if begin not in text or end not in text:
        raise SystemExit(f"bench_table: {a.readme} has no {begin} … {end} markers")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    with open(a.readme, "w") as f:
        f.write(head + begin + "\n" + table + "\n" + end + tail)
    os.makedirs(os.path.join(root, "docs/results"), exist_ok=True)
    with open(os.path.join(root, "docs/results/bench.json"), "w") as f:
        json.dump(
            {"date": date, "criterion_us": {f"{k[0]}_{k[1]}_{k[2]}": v for k, v in crit.items()},
             "warn_and_cue_us": warn_cue, "pedrisk_bench": runs, "memory": memory, "open3d": open3d},
            f, indent=1,
        )
    print(table)


if __name__ == "__main__":
    main()
