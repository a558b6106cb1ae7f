"""pedrisk on a ``dask.distributed`` cluster.

A batch is cut into shards exactly as the CLI's ``--shard K/N`` cuts it
(unit u goes to shard u mod N + 1); each shard is one Dask task that returns
its summary of raw counts (JSON text), and :func:`pedrisk.merge` pools them
into the table the unsharded run gives, byte for byte. A task is a pure
function of its arguments, so when a worker dies Dask runs its tasks again
elsewhere and the table does not change.

The same code runs on a laptop's ``LocalCluster``, on Slurm or PBS through
dask-jobqueue, and on Kubernetes through dask-kubernetes: only the
``Client`` differs (docs/scale-out.md). Inputs (recordings,
trajectory files) must be readable at the same path on every worker.

    from dask.distributed import Client, LocalCluster
    import pedrisk, pedrisk.dask
    with Client(LocalCluster(n_workers=2, threads_per_worker=1)) as client:
        result = pedrisk.dask.replay(client, ["bags/a", "bags/b"])
        print(result.text)
"""

from __future__ import annotations

from typing import Any, Callable, List, Optional, Sequence

from . import Config, PedriskError, RunResult, _paths, merge
from . import evaluate as _evaluate
from . import replay as _replay

__all__ = ["replay", "evaluate", "evaluate_configs", "map_shards"]


def _config(text: str) -> Optional[Config]:
    return Config.from_toml(text) if text else None


def _replay_shard(k: int, n: int, recordings: List[str], config_text: str, options: dict) -> str:
    # One thread per task: Dask's workers are the parallelism.
    return _replay(recordings, _config(config_text), shard=f"{k}/{n}", threads=1, **options).summary


def _evaluate_shard(k: int, n: int, config_text: str, options: dict) -> str:
    return _evaluate(shard=f"{k}/{n}", config=_config(config_text), threads=1, **options).summary


def _workers(client: Any) -> int:
    return max(1, len(client.scheduler_info().get("workers", {})))


def map_shards(client: Any, task: Callable[..., str], shards: int, *args: Any, retries: int = 2) -> RunResult:
    """Runs ``task(k, shards, *args)`` for k = 1..shards on the cluster and
    merges the summaries they return. ``retries``: how often a task that
    raised is tried again (a lost worker is handled by Dask itself)."""
    if shards < 1:
        raise ValueError("shards must be at least 1")
    futures = [client.submit(task, k, shards, *args, pure=True, retries=retries) for k in range(1, shards + 1)]
    summaries = client.gather(futures)
    return merge(summaries)


def replay(
    client: Any,
    recordings: Sequence[str],
    config: Optional[Config] = None,
    *,
    masks: bool = False,
    single_pass: bool = False,
    base_frame: Optional[str] = None,
    retries: int = 2,
) -> RunResult:
    """``pedrisk replay`` over the cluster: one task per recording. Returns the
    same table as ``pedrisk replay RECORDINGS`` on one machine. A recording
    that cannot be read makes the merge raise :class:`PedriskError`, naming it."""
    paths = _paths(recordings)
    if not paths:
        raise ValueError("replay needs at least one recording")
    options = {"masks": masks, "single_pass": single_pass, "base_frame": base_frame}
    config_text = config.to_toml() if config is not None else ""
    return map_shards(client, _replay_shard, len(paths), paths, config_text, options, retries=retries)


def evaluate(
    client: Any,
    *,
    shards: Optional[int] = None,
    config: Optional[Config] = None,
    retries: int = 2,
    **options: Any,
) -> RunResult:
    """``pedrisk evaluate`` over the cluster, the episodes cut into ``shards``
    tasks (default: four per worker). ``options`` are :func:`pedrisk.evaluate`'s
    keywords (trajectories as paths, scenes, experiment, noise_sigma, seed,
    velocity, jpdaf, ...)."""
    if "trajectories" in options:
        options["trajectories"] = _paths(options["trajectories"])
    for bad in ("shard", "threads", "out"):
        if bad in options:
            raise TypeError(f"pedrisk.dask.evaluate sets {bad} itself")
    n = shards if shards is not None else 4 * _workers(client)
    config_text = config.to_toml() if config is not None else ""
    return map_shards(client, _evaluate_shard, n, config_text, options, retries=retries)


def evaluate_configs(client: Any, configs: Sequence[Config], **options: Any) -> List[RunResult]:
    """Evaluates each candidate config (e.g. one generation of a genetic
    search, or a parameter grid) as one task, in parallel over the cluster;
    results in the order of ``configs``. ``options`` as :func:`pedrisk.evaluate`."""
    for bad in ("shard", "threads", "out", "config"):
        if bad in options:
            raise TypeError(f"pedrisk.dask.evaluate_configs sets {bad} itself")
    if "trajectories" in options:
        options["trajectories"] = _paths(options["trajectories"])
    futures = [client.submit(_evaluate_shard, 1, 1, c.to_toml(), options, pure=True, retries=2) for c in configs]
    return [merge([s]) for s in client.gather(futures)]

