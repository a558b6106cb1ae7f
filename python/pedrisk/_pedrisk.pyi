"""Type stubs of the Rust extension (pedrisk._pedrisk)."""

import os
from typing import Any, List, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt

_RunOutput = Tuple[str, str, Optional[str]]
_Path = Union[str, os.PathLike]

class PedriskError(Exception):
    """A bad input, config or file, or a failed write."""

class Config:
    """A pedrisk configuration (pedrisk.toml), validated as the CLI does."""

    def __init__(self, toml: Optional[str] = None) -> None: ...
    @staticmethod
    def from_toml(text: str) -> "Config": ...
    @staticmethod
    def load(path: _Path) -> "Config": ...
    def to_toml(self) -> str: ...
    def to_json(self) -> str: ...
    def to_dict(self) -> dict: ...
    def fingerprint(self) -> str: ...

def risk(
    states: npt.NDArray[np.float64],
    config: Optional[Config] = None,
    frames: Optional[npt.NDArray[np.int64]] = None,
) -> npt.NDArray[np.float64]: ...
def evaluate(
    *,
    trajectories: List[_Path] = ...,
    scenes: List[str] = ...,
    scene_files: List[_Path] = ...,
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
    out: Optional[_Path] = None,
) -> _RunOutput: ...
def replay(
    recordings: List[_Path],
    *,
    config: Optional[Config] = None,
    masks: bool = False,
    single_pass: bool = False,
    base_frame: Optional[str] = None,
    shard: Optional[str] = None,
    threads: Optional[int] = None,
    out: Optional[_Path] = None,
) -> _RunOutput: ...
def merge_summaries(summaries: List[str]) -> _RunOutput: ...
def version() -> str: ...
