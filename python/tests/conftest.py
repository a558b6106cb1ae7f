"""Shared fixtures: the pedrisk binary (for CLI cross-checks) and temp dirs."""

import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def pedrisk_bin() -> str:
    """The CLI built from this checkout (PEDRISK_BIN overrides)."""
    path = os.environ.get("PEDRISK_BIN", str(REPO / "target" / "release" / "pedrisk"))
    if not os.path.isfile(path):
        subprocess.run(["cargo", "build", "--release", "--bin", "pedrisk"], cwd=REPO, check=True)
    return path


def run(bin_: str, *args: str) -> str:
    p = subprocess.run([bin_, *args], capture_output=True, text=True)
    assert p.returncode == 0, f"{args}: {p.stderr}"
    return p.stdout


@pytest.fixture(scope="session")
def recordings(pedrisk_bin, tmp_path_factory):
    """Six simulated recordings (rosbag2 MCAP with ground truth)."""
    root = tmp_path_factory.mktemp("bags")
    paths = []
    for scene in ["side_left", "crossing_miss", "near_miss", "head_on", "side_right", "stops_short"]:
        out = root / scene
        run(pedrisk_bin, "simulate", scene, "--out", str(out), "--no-masks")
        paths.append(str(out))
    return paths
