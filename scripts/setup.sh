#!/usr/bin/env bash
# Installs what pedrisk's build and tests need on a fresh machine. CI calls
# this from .ci/run; run it yourself once on a new machine.
#
# The engine needs the Rust toolchain (with rustfmt and clippy for the
# checks); the cross-check scripts need Python 3 with the packages in
# scripts/requirements-ci.txt. Everything a test needs is installed here,
# never by hand.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"

need() { command -v "$1" >/dev/null 2>&1 || { echo "setup: '$1' is missing: $2" >&2; exit 1; }; }
need cargo "install the Rust toolchain (rustup)"
if ! cargo fmt --version >/dev/null 2>&1 || ! cargo clippy --version >/dev/null 2>&1; then
    rustup component add rustfmt clippy
fi
cargo --version
cargo fmt --version
cargo clippy --version
# Debian packages: libusb for Open3D's wheel (and librealsense), the ALSA
# headers for the `audio` feature (cpal), pkg-config for both.
apt_need=()
ldconfig -p | grep -q 'libusb-1.0.so.0' || apt_need+=(libusb-1.0-0)
dpkg -s libasound2-dev >/dev/null 2>&1 || apt_need+=(libasound2-dev)
command -v pkg-config >/dev/null || apt_need+=(pkg-config)
if [ ${#apt_need[@]} -gt 0 ]; then
    sudo=""; [ "$(id -u)" -eq 0 ] || sudo="sudo"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${apt_need[@]}"
fi
need python3 "install Python 3 (Debian: python3 python3-pip)"
python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore -r "$here/requirements-ci.txt"
python3 -c "import mcap, mcap_ros2, numpy, motmetrics, open3d, stonesoup, rosbags, dask, distributed, pytest; print('python tools:', 'mcap', mcap.__version__, 'numpy', numpy.__version__, 'motmetrics', motmetrics.__version__, 'open3d', open3d.__version__, 'stonesoup', stonesoup.__version__, 'dask', dask.__version__)"
python3 -m maturin --version
# librealsense 2.56.5 for the `realsense` feature (from the pyrealsense2 wheel).
bash "$here/setup_realsense.sh"
