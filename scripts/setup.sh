#!/usr/bin/env bash
# Installs what pedrisk's build and tests need on a fresh machine. CI calls
# this from .ci/run; run it yourself once on a new machine.
#
# Today the engine needs only the Rust toolchain (with rustfmt and clippy
# for the checks). Later stages add Debian packages and Python tools here,
# never by hand.
set -euo pipefail

need() { command -v "$1" >/dev/null 2>&1 || { echo "setup: '$1' is missing: $2" >&2; exit 1; }; }
need cargo "install the Rust toolchain (rustup)"
if ! cargo fmt --version >/dev/null 2>&1 || ! cargo clippy --version >/dev/null 2>&1; then
    rustup component add rustfmt clippy
fi
cargo --version
cargo fmt --version
cargo clippy --version
