"""select_real.py's leave-one-location-out choice, on made-up counts.

With `--predictor`, fold L's choice must read only the runs made with fold
L's model (on the three other locations) and L's held-out counts must come
from the same model's run; without it, every fold reads the one run. The
counts are built so that a mix-up picks another grid point or other counts.
"""

import json
import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
import predictors_real  # noqa: E402
import select_real  # noqa: E402

STEMS = [s for stems in select_real.LOCATIONS.values() for s in stems]
FOLDS = list(select_real.LOCATIONS)


def table(tp_of_stem):
    """An `evaluate --table-json` table: every method and variant with tp
    from `tp_of_stem`, fp = fn = 10, one row per file and a pooled row."""
    def scores(tp):
        return [{"method": m, "variant": v, "tp": tp, "fp": 10, "fn": 10}
                for m in select_real.METHODS for v in select_real.VARIANTS]
    rows = [{"label": f"1 {s} (1 wearers)", "scores": scores(tp_of_stem(s))} for s in STEMS]
    rows.append({"label": "1 real trajectories, pooled", "scores": scores(sum(tp_of_stem(s) for s in STEMS))})
    return {"rows": rows}


def location_of(stem):
    return next(L for L, stems in select_real.LOCATIONS.items() if stem in stems)


def run_selection(tmp_path, monkeypatch, argv, fake_run):
    monkeypatch.setattr(sys, "argv", ["select_real.py", "pedrisk", str(tmp_path), *argv])
    monkeypatch.setattr(select_real, "run", fake_run)
    monkeypatch.setattr(predictors_real, "fit", lambda binary, out, name, files, kind: f"model_{name}.json")
    select_real.main()
    with open(tmp_path / "selection.json") as f:
        return json.load(f)


def test_each_fold_chooses_and_scores_with_its_own_model(tmp_path, monkeypatch):
    # Grid point A is best on a location only in the runs of that
    # location's own model, B everywhere else. A fold that reads its own
    # model's runs never sees A ahead on its training locations (they are
    # not its own location), so every fold chooses B; its held-out counts
    # are then B's on its location with its model: tp 50 + the fold's index.
    def fake_run(binary, out, condition, name, text, files, noise, extra=()):
        fold = next((F for F in FOLDS if condition.endswith(f"_{F}")), None)
        point = "A" if "thr0.035_ttc3.0_rel0.0" in name and "_h2.0" not in name else "B"
        if condition.startswith("citr"):
            return table(lambda s: 7)
        assert fold is not None, condition
        assert f'model = "{os.path.abspath(f"model_{fold}.json")}"' in text
        def tp(stem):
            own = location_of(stem) == fold
            if point == "A":
                return 1000 if own else 1
            return 50 + FOLDS.index(fold) if own else 40
        return table(tp)

    result = run_selection(tmp_path, monkeypatch, ["--grid", "focused", "--predictor", "relative"], fake_run)
    assert list(result) == ["noisy"]
    risk = result["noisy"]["risk/hysteresis"]
    assert set(risk["chosen_per_fold"].values()) == {"track_thr0.035_ttc3.0_rel2.0"}
    # Held out: per location (its files) tp = (50 + fold index) per file.
    tp = sum(len(select_real.LOCATIONS[F]) * (50 + FOLDS.index(F)) for F in FOLDS)
    files = len(STEMS)
    assert risk["eth_ucy_held_out_iou"] == pytest.approx(tp / (tp + 20 * files))


def test_without_a_predictor_every_fold_reads_the_one_run(tmp_path, monkeypatch):
    # Point A is far ahead at UNIV only: every fold but UNIV's sees it and
    # chooses it; UNIV's fold chooses B on the other three.
    def fake_run(binary, out, condition, name, text, files, noise, extra=()):
        assert "[predictor]" not in text
        point = "A" if name == "track_thr0.035_ttc3.0_rel0.0" else "B"
        return table(lambda s: (500 if location_of(s) == "UNIV" else 10) if point == "A" else 20)

    result = run_selection(tmp_path, monkeypatch, ["--grid", "focused"], fake_run)
    chosen = result["noisy"]["risk/hysteresis"]["chosen_per_fold"]
    assert chosen["UNIV"] != "track_thr0.035_ttc3.0_rel0.0"
    assert all(chosen[F] == "track_thr0.035_ttc3.0_rel0.0" for F in FOLDS if F != "UNIV")
    assert set(result) == {"noisy", "clean"}


def test_entry_goes_into_every_configuration_and_its_name():
    """`--entry`: each configuration gets `entry_m` in its one [hysteresis]
    section (added where it had none) and a name of its own, so that runs
    cached without it are not reused; without it nothing changes."""
    focused = select_real.focused_grid()
    assert select_real.with_entry(focused, None) == focused
    both = select_real.with_entry(focused + [("plain", "[risk]\nthreshold = 0.02\n")], "1.0")
    import tomllib
    for (name, text), (old, _) in zip(both, focused + [("plain", "")]):
        assert name == f"{old}_entry1.0"
        config = tomllib.loads(text)
        assert config["hysteresis"]["entry_m"] == 1.0
    assert tomllib.loads(both[0][1])["hysteresis"]["release_m"] == tomllib.loads(focused[0][1])["hysteresis"]["release_m"]
    with pytest.raises(ValueError):
        select_real.with_entry(focused, "one")
