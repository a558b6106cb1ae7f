#!/usr/bin/env bash
# The firmware core (pedrisk-core) must not depend on the simulator, file
# formats, plotting, hardware or audio crates. Fails naming any it finds.
set -euo pipefail
cd "$(dirname "$0")/.."
forbidden='^(pedrisk-scenes|pedrisk-plugins|png|hound|mcap|plotters|realsense-rust|realsense-sys|cpal|foxglove|csv|image|zstd|lz4) '
tree="$(cargo tree -p pedrisk-core -e normal --prefix none)"
if found="$(grep -E "$forbidden" <<<"$tree" | sort -u)" && [ -n "$found" ]; then
  echo "pedrisk-core depends on crates firmware must not carry:" >&2
  echo "$found" >&2
  exit 1
fi
echo "pedrisk-core: $(sort -u <<<"$tree" | wc -l) crates, none of the simulator, file-format, plotting, hardware or audio crates"
