#!/usr/bin/env bash
# Repeated blocks in the non-test tree (what the architecture issue counts):
# the tracked sources without tests/, benches/, examples/, fuzz/, the
# crates' own tests/ folders and each file's trailing `#[cfg(test)] mod
# tests`, copied aside and passed to `duplicates`.
set -euo pipefail
cd "$(dirname "$0")/.."
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
git ls-files -co --exclude-standard '*.rs' | grep -vE '(^|/)(tests|benches|examples|fuzz)/' | while read -r f; do
  [ -f "$f" ] || continue
  mkdir -p "$tmp/$(dirname "$f")"
  # Unit tests stand at the end of their file, after `#[cfg(test)]` + `mod tests`.
  awk '/^#\[cfg\(test\)\]$/ { held = $0; next }
       held != "" && /^mod tests/ { exit }
       held != "" { print held; held = "" }
       { print }' "$f" > "$tmp/$f"
done
duplicates --repo "$tmp" --most "${1:-8}"
