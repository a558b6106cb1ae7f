#!/usr/bin/env bash
# The stress run of docs/commands.md ("Hostile input: limits and refusals"): the
# largest input each documented limit allows, run through the release
# binary, with wall time and peak RSS (GNU time). Prints a Markdown table.
#
#   scripts/stress.sh [PEDRISK_BINARY]
#
# Needs python3 and /usr/bin/time. Takes a few minutes on 2 cores; the
# inputs (about 600 MB) go to a temporary directory removed at the end.
set -euo pipefail
bin="$(realpath "${1:-target/release/pedrisk}")"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
cd "$tmp"

python3 - <<'PY'
import math, random
random.seed(1)
MiB = 1 << 20

# A config of 4 MiB (MAX_CONFIG_BYTES) less a byte: one key, the rest comments.
body = "[risk]\nthreshold = 0.03\n"
line = "# " + "x" * 76 + "\n"
with open("config_4mib.toml", "w") as f:
    f.write(body)
    f.write(line * ((4 * MiB - 1 - len(body)) // len(line)))

# A scene at every cap at once: 500 items (MAX_SCENE_ITEMS), 3600 s
# (the duration cap), walkers crossing a 60 m square.
def scene(name, n, duration):
    s = [f'name = "{name}"', 'intent = "every cap at once"', f"duration_s = {duration}",
         "[user]", "start = [0, 0]", "path = [{ to = [4000, 0], speed = 1.2 }]"]
    for i in range(n):
        x, y = random.uniform(-30, 30), random.uniform(-30, 30)
        s += ["[[objects]]", f"id = {i + 1}", 'kind = "person"', f"start = [{x:.2f}, {y:.2f}]",
              f"path = [{{ to = [{x + 3000:.2f}, {-y:.2f}], speed = 1.3 }}]"]
    open(f"{name}.toml", "w").write("\n".join(s) + "\n")
scene("scene_500_3600s", 500, 3600)
scene("scene_500_60s", 500, 60)

# A trajectory file at the size cap (MAX_CSV_BYTES = 256 MiB) less a little:
# 0.4 s steps (ETH/UCY's rate), people standing about for 20 s each, 25 at a
# time. Nobody walks 4 m, so `evaluate` reads and checks all of it and then
# refuses it (exit 2, no wearer): the cost of the size limit itself. What an
# evaluation then costs grows with wearers × their span × the objects around
# them (docs/commands.md: about 41 s for the 7 ETH/UCY files).
with open("trajectories_256mib.csv", "w") as f:
    f.write("t_s,id,x_m,y_m\n")
    size, pid, t0 = 0, 0, 0.0
    while size < 256 * MiB - 8192:
        rows = []
        for j in range(25):
            x, y = random.uniform(-20, 20), random.uniform(-20, 20)
            rows += [f"{t0 + k * 0.4:.1f},{pid + j},{x + 0.01 * k:.3f},{y:.3f}\n" for k in range(50)]
        block = "".join(rows)
        if size + len(block) > 256 * MiB - 8192:
            break
        f.write(block)
        size += len(block)
        pid += 25
        t0 += 20.0

# Detections for `track`: 100 walkers in a 10 × 10 grid (MAX_DETECTIONS_PER_FRAME
# per frame), 15 Hz; at the size cap for the Kalman tracker, and 3000 frames
# (200 s) for the particle filter.
def detections(path, max_bytes, max_frames):
    with open(path, "w") as f:
        f.write("t_s,x_m,y_m\n")
        size, k = 0, 0
        while k < max_frames:
            t = k / 15.0
            rows = "".join(f"{t:.4f},{-6 + (j % 10) * 1.4 + 0.3 * math.sin(t + j):.3f},{-6 + (j // 10) * 1.4:.3f}\n" for j in range(100))
            if size + len(rows) > max_bytes:
                break
            f.write(rows)
            size += len(rows)
            k += 1
detections("detections_256mib.csv", 256 * MiB - 4096, 10**9)
detections("detections_pf.csv", 256 * MiB, 3000)
PY

row() { # label, command...
  local label="$1"; shift
  local code=0
  /usr/bin/time -f '%e %M' -o "$tmp/time.txt" "$@" > /dev/null 2> "$tmp/stderr.txt" || code=$?
  local secs kb
  read -r secs kb < <(tail -1 "$tmp/time.txt")
  printf '| %s | %s s | %s MB | %s |\n' "$label" "$secs" "$((kb / 1024))" "$code"
}

echo "| input at its limit | wall | peak RSS | exit |"
echo "|---|---|---|---|"
row "config --check, 4 MiB config (MAX_CONFIG_BYTES)" "$bin" config --check config_4mib.toml
row "evaluate, scene of 500 objects × 3600 s (MAX_SCENE_ITEMS, duration cap), experiment 1" \
  "$bin" evaluate --experiment 1 --scene-file scene_500_3600s.toml --no-jpdaf --threads 1
row "evaluate, scene of 500 objects × 60 s, experiment 3 (rendered, Kalman)" \
  "$bin" evaluate --experiment 3 --scene-file scene_500_60s.toml --no-jpdaf --threads 1
row "evaluate, 256 MiB trajectory file (MAX_CSV_BYTES): read, checked, refused (no wearer)" \
  "$bin" evaluate --trajectories trajectories_256mib.csv
row "track, 256 MiB of detections, 100 per frame (MAX_DETECTIONS_PER_FRAME), Kalman" \
  "$bin" track detections_256mib.csv --out tracks.csv --tracker kalman
row "track, 3000 frames of 100 detections, particle filter + JPDA" \
  "$bin" track detections_pf.csv --out tracks_pf.csv --tracker particle
