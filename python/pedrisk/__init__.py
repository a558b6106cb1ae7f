"""pedrisk from Python: the collision-risk model on numpy arrays, evaluation
of scenes and real trajectories, replay of recordings, and the exact merge of
sharded runs (what :mod:`pedrisk.dask` distributes).

Everything here calls the same Rust code as the ``pedrisk`` command line, so
the numbers are the CLI's: ``pedrisk.replay(paths).table_json`` is the text of
``pedrisk replay PATHS --out DIR``'s ``table.json``.

Errors are :class:`PedriskError` (bad inputs, configs, files) or
:class:`ValueError` (badly shaped arrays); the engine never panics across the
boundary.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from typing import Any, Iterable, Optional, Sequence, Union

import numpy as np

from . import _pedrisk
from ._pedrisk import Config, PedriskError

__all__ = [
    "Config",
    "PedriskError",
    "RunResult",
    "risk",
    "evaluate",
    "replay",
    "merge",
    "version",
]

PathLike = Union[str, "os.PathLike[str]"]


@dataclass
class RunResult:
    """What a run (or a merge of shards) measured.

    ``table``: the parsed ``table.json`` (pooled rows, per-episode counts,
    noise, config), or None when nothing was scored; ``table_json``: its exact
    text; ``text``: what the CLI prints; ``summary``: the run's summary of raw
    counts as JSON text (what :func:`merge` pools).
    """

    text: str
    summary: str
    table_json: Optional[str]
    table: Optional[dict] = field(default=None)

    @classmethod
    def _from(cls, out: tuple) -> "RunResult":
        text, summary, table_json = out
        return cls(text, summary, table_json, json.loads(table_json) if table_json is not None else None)

    @property
    def episodes(self) -> list:
        """Per-episode (or per-recording) counts of this run."""
        return json.loads(self.summary)["episodes"]

    @property
    def failed(self) -> list:
        """Units (recordings) that failed, with their errors."""
        return json.loads(self.summary)["failed"]

    def iou(self, method: str = "risk", variant: str = "hysteresis", row: int = 0) -> float:
        """IoU of one method and variant in a row of the table."""
        if self.table is None:
            raise PedriskError("nothing was scored (no ground truth)")
        for s in self.table["rows"][row]["scores"]:
            if s["method"] == method and s["variant"] == variant:
                return float(s["iou"])
        raise KeyError(f"no {method}/{variant} in row {row}")


def version() -> str:
    """The Rust engine's version."""
    return _pedrisk.version()


def risk(states: Any, config: Optional[Config] = None, frames: Any = None) -> np.ndarray:
    """Collision risk of each object, as the pipeline's risk stage computes it.

    ``states``: (N, 4) array of ``[px, py, vx, vy]`` in the wearer's frame
    (x forward, y left; m and m/s). Objects of one frame compete for the
    wearer, so ``frames`` (N integers; each frame's rows contiguous) groups
    them; without it all rows are one frame. ``config``: a
    :class:`Config` (its ``[risk]`` section), defaults otherwise. Returns the
    (N,) risks R_i. With ``uncertainty = "track"`` the fixed growth is used:
    track covariances are not taken here.
    """
    arr = np.ascontiguousarray(states, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"states must be an (N, 4) array of px, py, vx, vy; got shape {arr.shape}")
    f = None if frames is None else np.ascontiguousarray(frames, dtype=np.int64).reshape(-1)
    return _pedrisk.risk(arr, config, f)


def _paths(p: Union[PathLike, Iterable[PathLike], None]) -> list:
    if p is None:
        return []
    if isinstance(p, (str, os.PathLike)):
        return [os.fspath(p)]
    return [os.fspath(x) for x in p]


def evaluate(
    trajectories: Union[PathLike, Sequence[PathLike], np.ndarray, None] = None,
    *,
    scenes: Sequence[str] = (),
    scene_files: Union[PathLike, Sequence[PathLike], None] = None,
    builtin: bool = False,
    experiment: int = 1,
    config: Optional[Config] = None,
    noise_sigma: float = 0.0,
    id_swap: float = 0.0,
    seed: int = 0,
    velocity: str = "auto",
    jpdaf: bool = True,
    max_gap_s: Optional[float] = None,
    shard: Optional[str] = None,
    threads: Optional[int] = None,
    out: Optional[PathLike] = None,
    name: str = "trajectories",
) -> RunResult:
    """``pedrisk evaluate``: built-in scenes (default), scene files, or real
    trajectories.

    ``trajectories``: CSV files or directories (``t_s,id,x_m,y_m``), or an
    (M, 4) array of those columns (evaluated as a file called ``name``);
    every pedestrian who walks 4 m or more is the wearer in turn.
    ``velocity``: ``auto``, ``tracker``, ``differenced`` or ``truth`` (as the
    CLI's ``--velocity``). ``shard``: ``"K/N"`` runs only that shard of the
    episodes (merge the shards' summaries with :func:`merge`).
    """
    tmp = None
    try:
        if isinstance(trajectories, np.ndarray) or (
            trajectories is not None
            and not isinstance(trajectories, (str, os.PathLike))
            and len(trajectories) > 0
            and not isinstance(trajectories[0], (str, os.PathLike))
        ):
            arr = np.asarray(trajectories, dtype=np.float64)
            if arr.ndim != 2 or arr.shape[1] != 4:
                raise ValueError(f"a trajectory array must be (M, 4): t_s, id, x_m, y_m; got {arr.shape}")
            tmp = tempfile.TemporaryDirectory(prefix="pedrisk-")
            path = os.path.join(tmp.name, f"{name}.csv")
            # %.17g: every float64 exactly, so the Rust reader sees these numbers.
            np.savetxt(path, arr, delimiter=",", header="t_s,id,x_m,y_m", comments="", fmt=["%.17g", "%d", "%.17g", "%.17g"])
            traj = [path]
        else:
            traj = _paths(trajectories)
        out_ = _pedrisk.evaluate(
            trajectories=traj,
            scenes=list(scenes),
            scene_files=_paths(scene_files),
            builtin=builtin,
            experiment=experiment,
            config=config,
            noise_sigma=noise_sigma,
            id_swap=id_swap,
            seed=seed,
            velocity=velocity,
            jpdaf=jpdaf,
            max_gap_s=max_gap_s,
            shard=shard,
            threads=threads,
            out=None if out is None else os.fspath(out),
        )
        return RunResult._from(out_)
    finally:
        if tmp is not None:
            tmp.cleanup()


def replay(
    recordings: Union[PathLike, Sequence[PathLike]],
    config: Optional[Config] = None,
    *,
    masks: bool = False,
    single_pass: bool = False,
    base_frame: Optional[str] = None,
    shard: Optional[str] = None,
    threads: Optional[int] = None,
    out: Optional[PathLike] = None,
) -> RunResult:
    """``pedrisk replay``: recordings (rosbag2 MCAP folders or files) through
    the pipeline, scored where they carry ground truth. A recording that
    cannot be read is listed in ``RunResult.failed`` (and :func:`merge`
    refuses a run with failures)."""
    return RunResult._from(
        _pedrisk.replay(
            _paths(recordings),
            config=config,
            masks=masks,
            single_pass=single_pass,
            base_frame=base_frame,
            shard=shard,
            threads=threads,
            out=None if out is None else os.fspath(out),
        )
    )


def merge(parts: Iterable[Union[RunResult, str]]) -> RunResult:
    """Pools the shards of one run (RunResults or their ``summary`` texts)
    into the whole run's result: the unsharded table, byte for byte. Shards
    of different runs (config, version, inputs, settings), a missing or
    repeated shard, or a shard with failures raise :class:`PedriskError`."""
    texts = [p.summary if isinstance(p, RunResult) else p for p in parts]
    return RunResult._from(_pedrisk.merge_summaries(texts))

