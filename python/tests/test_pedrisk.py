"""The Python package against the CLI and an independent numpy reference."""

import csv
import math
import pathlib

import numpy as np
import pytest

import pedrisk
from conftest import run


def reference_risk(states: np.ndarray, p: dict) -> np.ndarray:
    """The risk model of BRIEF §4.3 written again in numpy, one object at a
    time (the 'pure-numpy loop over objects' the binding is measured
    against): linear prediction, σ growing along and across the motion,
    Gaussian overlap with the wearer, one survival function for all."""
    steps = max(1, round(p["horizon_s"] / p["interval_s"]))
    ds = p["interval_s"]
    k = np.arange(steps, dtype=np.float64)
    s = k * ds if p["sampling"] == "left" else (k + 0.5) * ds
    base = p["sigma0_m"] + p["growth_base_mps"] * s
    user = np.minimum(p["user_sigma0_m"] + p["user_growth_mps"] * s, p["sigma_max_m"])
    norm = (1.0 / p["event_duration_s"]) / (2.0 * math.pi)
    rates = np.zeros((len(states), steps))
    for i, (px, py, vx, vy) in enumerate(states):
        speed = math.hypot(vx, vy)
        ex, ey = (vx / speed, vy / speed) if speed > 0 else (1.0, 0.0)
        p_lon = px * ex + py * ey
        p_lat = -px * ey + py * ex
        lon = np.minimum(base + p["growth_lon"] * speed * s, p["sigma_max_m"])
        lat = np.minimum(base + p["growth_lat"] * speed * s, p["sigma_max_m"])
        a = lon * lon + user * user
        b = lat * lat + user * user
        dl = p_lon + speed * s
        expo = -0.5 * (dl * dl * b + p_lat * p_lat * a) / (a * b)
        rates[i] = np.where(expo > -60.0, np.exp(expo) / np.sqrt(a * b) * norm, 0.0)
    total = rates.sum(axis=0)
    lam = p["escape_rate_hz"] + total
    leave = 1.0 - np.exp(-lam * ds)
    survival = np.concatenate([[1.0], np.cumprod(1.0 - leave)[:-1]])
    weight = np.where(lam > 0, survival * leave / np.where(lam > 0, lam, 1.0), survival * ds)
    return (rates * weight).sum(axis=1)


def random_frames(n_frames: int, per_frame: int, seed: int = 7):
    rng = np.random.default_rng(seed)
    n = n_frames * per_frame
    states = np.column_stack(
        [rng.uniform(-1, 12, n), rng.uniform(-6, 6, n), rng.normal(0, 1.2, n), rng.normal(0, 1.2, n)]
    )
    frames = np.repeat(np.arange(n_frames), per_frame)
    return states, frames


def test_risk_equals_the_numpy_reference_on_10000_random_states():
    states, frames = random_frames(1000, 10)
    cfg = pedrisk.Config()
    params = cfg.to_dict()["risk"]
    got = pedrisk.risk(states, cfg, frames)
    want = np.concatenate([reference_risk(states[f * 10 : (f + 1) * 10], params) for f in range(1000)])
    assert got.shape == (10000,)
    assert np.max(np.abs(got - want)) < 1e-12
    # Not a constant: risks span near zero to near one.
    assert got.max() > 0.3 and got.min() < 1e-6
    # Midpoint sampling and another threshold are the config's, too.
    mid = pedrisk.Config.from_toml('[risk]\nsampling = "midpoint"\ngrowth_lon = 0.3\n')
    got_mid = pedrisk.risk(states[:50], mid, frames[:50])
    want_mid = np.concatenate(
        [reference_risk(states[f * 10 : (f + 1) * 10], mid.to_dict()["risk"]) for f in range(5)]
    )
    assert np.max(np.abs(got_mid - want_mid)) < 1e-12
    assert np.max(np.abs(got_mid - got[:50])) > 1e-6


def test_risk_equals_what_the_pipeline_logged(pedrisk_bin, tmp_path):
    """states.csv is what the risk stage received, warnings.csv its value."""
    out = tmp_path / "run"
    run(pedrisk_bin, "evaluate", "--experiment", "1", "--scene", "crowd", "--scene", "converging", "--out", str(out))
    checked = 0
    for scene in ["crowd", "converging"]:
        with open(out / scene / "states.csv") as f:
            rows = list(csv.DictReader(f))
        logged = {}
        with open(out / scene / "warnings.csv") as f:
            for r in csv.DictReader(f):
                if r["method"] == "risk" and r["variant"] == "plain":
                    logged[(r["t_s"], r["id"])] = float(r["value"])
        states = np.array([[float(r[c]) for c in ("px_m", "py_m", "vx_mps", "vy_mps")] for r in rows])
        times = [r["t_s"] for r in rows]
        _, frames = np.unique(np.array(times), return_inverse=True)
        got = pedrisk.risk(states, None, frames)
        for r, value in zip(rows, got):
            assert abs(value - logged[(r["t_s"], r["id"])]) < 1e-12
            checked += 1
    assert checked > 500


def test_bad_arrays_and_configs_raise_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="not finite"):
        pedrisk.risk(np.array([[1.0, np.nan, 0, 0]]))
    with pytest.raises(ValueError, match=r"\(N, 4\)"):
        pedrisk.risk(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="two separate runs"):
        pedrisk.risk(np.zeros((3, 4)), frames=[1, 2, 1])
    with pytest.raises(ValueError, match="entries"):
        pedrisk.risk(np.zeros((3, 4)), frames=[1, 2])
    with pytest.raises(pedrisk.PedriskError, match="threshold"):
        pedrisk.Config.from_toml("[risk]\nthreshold = 7\n")
    with pytest.raises(pedrisk.PedriskError, match="unknown"):
        pedrisk.Config.from_toml("[risk]\nthreshhold = 0.1\n")
    with pytest.raises(pedrisk.PedriskError):
        pedrisk.Config.load(tmp_path / "absent.toml")
    with pytest.raises(pedrisk.PedriskError, match="experiment"):
        pedrisk.evaluate(experiment=9)
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,id,x_m\n0,1,2\n")
    with pytest.raises(pedrisk.PedriskError):
        pedrisk.evaluate(bad)
    assert pedrisk.risk(np.zeros((0, 4))).shape == (0,)


def test_evaluate_equals_the_cli_and_takes_arrays(pedrisk_bin, tmp_path):
    out = tmp_path / "cli"
    text = run(pedrisk_bin, "evaluate", "--noise-sigma", "0.1", "--seed", "2", "--out", str(out))
    r = pedrisk.evaluate(noise_sigma=0.1, seed=2)
    assert r.table_json == (out / "table.json").read_text()
    assert r.text == text
    # A trajectory array is evaluated as the same file would be.
    rng = np.random.default_rng(1)
    t = np.arange(0, 20, 0.4)
    rows = []
    for pid in range(6):
        x0, y0 = rng.uniform(-8, 8, 2)
        vx, vy = rng.normal(0, 1.0, 2)
        rows += [[ti, pid, x0 + vx * ti, y0 + vy * ti] for ti in t]
    arr = np.array(rows)
    path = tmp_path / "walk.csv"
    np.savetxt(path, arr, delimiter=",", header="t_s,id,x_m,y_m", comments="", fmt=["%.17g", "%d", "%.17g", "%.17g"])
    from_file = pedrisk.evaluate(path)
    from_array = pedrisk.evaluate(arr, name="walk")
    assert from_file.table["rows"] == from_array.table["rows"]
    assert len(from_file.episodes) == 6


def test_replay_and_merge_equal_the_cli(pedrisk_bin, recordings, tmp_path):
    few = recordings[:3]
    out = tmp_path / "cli"
    run(pedrisk_bin, "replay", *few, "--single-pass", "--out", str(out))
    whole = pedrisk.replay(few, single_pass=True)
    assert whole.table_json == (out / "table.json").read_text()
    parts = [pedrisk.replay(few, single_pass=True, shard=f"{k}/3") for k in (3, 1, 2)]
    assert [len(p.episodes) for p in parts] == [1, 1, 1]
    merged = pedrisk.merge(parts)
    assert merged.table_json == whole.table_json
    with pytest.raises(pedrisk.PedriskError, match="missing"):
        pedrisk.merge(parts[:2])
    other = pedrisk.replay(few, pedrisk.Config.from_toml("[risk]\nthreshold = 0.05\n"), single_pass=True, shard="3/3")
    with pytest.raises(pedrisk.PedriskError, match="different configs"):
        pedrisk.merge([parts[1], parts[2], other])
    broken = pedrisk.replay([few[0], str(tmp_path / "absent")], single_pass=True)
    assert len(broken.failed) == 1 and "absent" in broken.failed[0]["input"]
