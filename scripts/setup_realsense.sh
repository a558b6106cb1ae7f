#!/usr/bin/env bash
# Installs librealsense 2.56.5 for the `realsense` cargo feature.
#
# librealsense is not packaged in Debian. The PyPI wheel pyrealsense2
# 2.56.5.9235 links librealsense statically into its Python extension
# module, which therefore exports the whole rs2_* C API. This script takes
# that module, installs it as librealsense2.so (with libpython as a needed
# library, since the module also holds the Python bindings), and writes a
# realsense2.pc so that realsense-sys (pre-generated bindings, no bindgen)
# finds and links it. The prefix defaults to /usr/local, which pkg-config
# and the dynamic loader search without any environment variable; with
# another PREFIX set PKG_CONFIG_PATH and LD_LIBRARY_PATH as printed.
#
# The module also carries its own LZ4 and xxHash, exported. A program that
# links another LZ4 (pedrisk does, through the MCAP crates) exports its
# copy, the dynamic linker binds librealsense's calls to it, and playback
# of a .bag fails ("Config cannot be resolved"). The script renames those
# symbols inside the library (rs2_LZ4_*, rs2_XXH*), so each side keeps its
# own. Renaming needs patchelf ≥ 0.18 (--rename-dynamic-symbols); Debian 12
# has 0.14, so patchelf comes from PyPI into a throw-away venv.
#
# Needs: python3 with pip and venv, and the Debian packages libusb-1.0-0,
# pkg-config and libpython3.11 (installed here when missing).
set -euo pipefail

version=2.56.5
wheel_version=2.56.5.9235
prefix="${PREFIX:-/usr/local}"
lib="$prefix/lib"
pc="$lib/pkgconfig/realsense2.pc"

sudo=""; [ "$(id -u)" -eq 0 ] || sudo="sudo"

stamp="pedrisk-setup 2"
if [ -f "$lib/librealsense2.so" ] && grep -q "Version: $version" "$pc" 2>/dev/null && grep -q "$stamp" "$pc"; then
    echo "setup_realsense: librealsense $version already in $lib"
    exit 0
fi

apt_need=()
ldconfig -p | grep -q 'libusb-1.0.so.0' || apt_need+=(libusb-1.0-0)
ldconfig -p | grep -q 'libpython3.11.so.1.0' || apt_need+=(libpython3.11)
command -v pkg-config >/dev/null || apt_need+=(pkg-config)
if [ ${#apt_need[@]} -gt 0 ]; then
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${apt_need[@]}"
fi

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
# The wheel is for CPython 3.11 on x86_64; pip download picks it whatever
# the local Python is.
python3 -m pip download --quiet --disable-pip-version-check --no-deps \
    --only-binary=:all: --python-version 3.11 --platform manylinux1_x86_64 \
    "pyrealsense2==$wheel_version" -d "$work"
python3 -m zipfile -e "$work"/pyrealsense2-"$wheel_version"-*.whl "$work/wheel"
module="$(ls "$work"/wheel/pyrealsense2/pyrealsense2.cpython-311-*.so)"
python3 -m venv "$work/venv"
"$work/venv/bin/pip" install --quiet --disable-pip-version-check "patchelf==0.19.3.0"
patchelf="$work/venv/bin/patchelf"

cp "$module" "$work/librealsense2.so"
nm -D "$work/librealsense2.so" | awk '$NF ~ /^(LZ4|XXH)/ { print $NF, "rs2_" $NF }' | sort -u > "$work/rename.map"
"$patchelf" --rename-dynamic-symbols "$work/rename.map" "$work/librealsense2.so"
"$patchelf" --set-soname librealsense2.so "$work/librealsense2.so"
"$patchelf" --add-needed libpython3.11.so.1.0 "$work/librealsense2.so"
# Check it before installing: the C API is there, no LZ4 is exported.
nm -D --defined-only "$work/librealsense2.so" | grep ' rs2_create_context$' >/dev/null \
    || { echo "setup_realsense: rs2_create_context not exported by the wheel's module" >&2; exit 1; }
if nm -D --defined-only "$work/librealsense2.so" | grep -E ' (LZ4|XXH)' >/dev/null; then
    echo "setup_realsense: LZ4 symbols still exported after renaming" >&2; exit 1
fi

$sudo install -d "$lib/pkgconfig"
$sudo install -m 0755 "$work/librealsense2.so" "$lib/librealsense2.so"
cat > "$work/realsense2.pc" <<PC
prefix=$prefix
libdir=\${prefix}/lib
includedir=\${prefix}/include

Name: realsense2
Description: Intel RealSense SDK 2.0 (librealsense, from the pyrealsense2 $wheel_version wheel; $stamp)
Version: $version
Libs: -L\${libdir} -lrealsense2
Cflags: -I\${includedir}
PC
$sudo install -m 0644 "$work/realsense2.pc" "$pc"
[ "$prefix" = /usr/local ] && $sudo ldconfig
echo "setup_realsense: installed librealsense $version in $lib"
if [ "$prefix" != /usr/local ]; then
    echo "  export PKG_CONFIG_PATH=$lib/pkgconfig:\${PKG_CONFIG_PATH:-}"
    echo "  export LD_LIBRARY_PATH=$lib:\${LD_LIBRARY_PATH:-}"
fi
