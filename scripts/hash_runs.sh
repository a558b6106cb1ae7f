#!/usr/bin/env bash
# Hashes every run file of experiments 1-5 (--out) and of the real-trajectory
# runs, so that a refactor or an optimisation that must not change behaviour
# can be checked: run it before and after and compare the last line.
#
#   scripts/hash_runs.sh [PEDRISK_BINARY] [OUT_DIR]
#
# Prints one "sha256  path" line per file, then "total <sha256 of those lines>".
# The trajectory runs need the shared data (../shared/data or PEDRISK_DATA);
# without it they are left out, and the script says so.
set -euo pipefail
bin="${1:-target/release/pedrisk}"
if [ -n "${2:-}" ]; then
  out="$2"
else
  # The trajectory runs write about 11 GB: a temporary output goes when done.
  out="$(mktemp -d)"
  trap 'rm -rf "$out"' EXIT
fi
data="${PEDRISK_DATA:-$(dirname "$0")/../../shared/data}"
mkdir -p "$out"
for e in 1 2 3 4 5; do
  "$bin" evaluate --experiment "$e" --out "$out/exp$e" --force > "$out/exp$e.txt"
done
if [ -d "$data/pedestrians" ]; then
  "$bin" evaluate --trajectories "$data/pedestrians" --noise-sigma 0.1 --seed 1 --out "$out/eth_ucy" --force > "$out/eth_ucy.txt"
else
  echo "note: no shared data at $data: trajectory runs left out" >&2
fi
# report.json holds the run's own timings (timing_us_per_frame, wall_s),
# which differ on every run, and the version and commit built from: those
# keys are left out of its hash. The
# run.json manifests are left out, so that totals compare with runs made
# before pedrisk wrote them (--force: a second run into OUT_DIR replaces it).
python3 - "$out" > "$out/hashes.txt" <<'PY'
import hashlib, json, os, sys
root = sys.argv[1]
files = sorted(
    os.path.relpath(os.path.join(d, f), root)
    for d, _, fs in os.walk(root) for f in fs if f not in ("hashes.txt", "run.json")
)
for rel in files:
    data = open(os.path.join(root, rel), "rb").read()
    if rel.endswith("report.json"):
        doc = json.loads(data)
        for key in ("timing_us_per_frame", "wall_s", "commit", "pedrisk_version"):
            doc.pop(key, None)
        data = json.dumps(doc, sort_keys=True).encode()
    print(hashlib.sha256(data).hexdigest(), "./" + rel)
PY
cat "$out/hashes.txt"
echo "total $(sha256sum < "$out/hashes.txt" | cut -d' ' -f1)"
