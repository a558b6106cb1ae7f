"""seed_spread.py's seed lists, config rewrite and aggregation, on made-up tables."""

import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
import seed_spread  # noqa: E402

CONFIG = """[risk]
seed = 99
threshold = 0.02

[perception.particle]
particles = 500
seed = 0

[perception.particle.hold]
seed = 5
"""


def test_seed_lists():
    assert seed_spread.parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert seed_spread.parse_seeds("3") == [3]
    assert seed_spread.parse_seeds("0,2, 7") == [0, 2, 7]
    assert seed_spread.parse_seeds("1-2,5") == [1, 2, 5]
    for bad in ["", "4-1", "-1", "1,1", "a"]:
        with pytest.raises(ValueError):
            seed_spread.parse_seeds(bad)


def test_only_the_particle_filters_seed_changes():
    out = seed_spread.with_particle_seed(CONFIG, 7)
    lines = out.splitlines()
    assert lines.count("seed = 7") == 1
    # The other sections' keys named seed are left alone.
    assert "seed = 99" in lines and "seed = 5" in lines and "seed = 0" not in lines
    assert lines.index("seed = 7") > lines.index("[perception.particle]")
    assert lines.index("seed = 7") < lines.index("[perception.particle.hold]")
    with pytest.raises(ValueError):
        seed_spread.with_particle_seed("[risk]\nseed = 1\n", 3)


def table(tp):
    """A table whose cells have tp from tp[(method, variant)] and fp = fn = 10;
    a cell with tp None has no frames at all."""
    scores = []
    for m in seed_spread.METHODS:
        for v in seed_spread.VARIANTS:
            t = tp.get((m, v), 30)
            scores.append({"method": m, "variant": v, "tp": t or 0, "fp": 0 if t is None else 10,
                           "fn": 0 if t is None else 10})
    return {"rows": [{"label": "5 Camera", "scores": scores}]}


def test_mean_spread_leader_and_seeds_ahead():
    # IoU = tp / (tp + 20): 80 → 80 %, 30 → 60 %, 180 → 90 %.
    seeds = [
        (0, seed_spread.cells(table({("risk", "jpdaf"): 80, ("ttc", "jpdaf"): 180, ("distance", "plain"): None}))),
        (1, seed_spread.cells(table({("risk", "jpdaf"): 180, ("ttc", "jpdaf"): 30, ("distance", "plain"): None}))),
        (2, seed_spread.cells(table({("risk", "jpdaf"): 180, ("ttc", "jpdaf"): 80, ("distance", "plain"): None}))),
    ]
    row = seed_spread.aggregate(seeds)["5 Camera"]
    risk = row["cells"]["risk/jpdaf"]
    assert risk["values"] == pytest.approx([80.0, 90.0, 90.0])
    assert risk["mean"] == pytest.approx(260.0 / 3)
    assert risk["sd"] == pytest.approx((100.0 / 3) ** 0.5)
    assert (risk["min"], risk["max"]) == (pytest.approx(80.0), pytest.approx(90.0))
    assert row["blocks"]["jpdaf"] == {"best_on_mean": "risk", "risk_ahead_of_ttc_at": 2}
    # Equal everywhere: no seed counts as ahead.
    assert row["blocks"]["hysteresis"]["risk_ahead_of_ttc_at"] == 0
    # A cell with no frames is left out, not read as 0.
    assert "distance/plain" not in row["cells"]
    assert row["blocks"]["plain"]["best_on_mean"] in ("risk", "ttc")
