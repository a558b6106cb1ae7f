"""pedrisk.dask on a real dask.distributed cluster on 127.0.0.1: a scheduler
and two worker processes, started as a deployment starts them (the `dask`
command line), a worker killed mid-batch, and the cluster shut down."""

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

distributed = pytest.importorskip("distributed")

import pedrisk  # noqa: E402
import pedrisk.dask  # noqa: E402
from conftest import run  # noqa: E402


def _dask(*args: str, log) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_" + args[0], *args[1:]],
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


@pytest.fixture
def cluster(tmp_path):
    """Scheduler + two single-threaded workers without nannies (a killed
    worker stays dead: the batch must finish on the other)."""
    sched_file = tmp_path / "scheduler.json"
    log = open(tmp_path / "dask.log", "w")
    procs = [_dask("scheduler", "--host", "127.0.0.1", "--port", "0", "--scheduler-file", str(sched_file),
                   "--no-dashboard", log=log)]
    client = None
    try:
        deadline = time.time() + 60
        while not sched_file.exists() and time.time() < deadline:
            time.sleep(0.2)
        for _ in range(2):
            procs.append(_dask("worker", "--scheduler-file", str(sched_file), "--nthreads", "1", "--no-nanny",
                               "--no-dashboard", "--host", "127.0.0.1", log=log))
        client = distributed.Client(scheduler_file=str(sched_file), timeout=60)
        client.wait_for_workers(2, timeout=60)
        yield client, procs
    finally:
        # The scheduler closes its workers, then itself; whatever is left is
        # terminated, then killed, and every process is reaped.
        if client is not None:
            try:
                client.shutdown()
            except Exception:  # noqa: BLE001 - a cluster already gone is fine here
                pass
            client.close()
        for sig in (None, signal.SIGTERM, signal.SIGKILL):
            for p in procs:
                if p.poll() is None and sig is not None:
                    try:
                        os.killpg(p.pid, sig)
                    except ProcessLookupError:
                        pass
            for p in procs:
                try:
                    p.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    pass
        log.close()
    assert all(p.poll() is not None for p in procs), "the cluster is shut down"


def test_dask_replay_equals_the_cli_and_survives_a_killed_worker(cluster, pedrisk_bin, recordings, tmp_path):
    client, procs = cluster
    assert len(recordings) >= 6
    out = tmp_path / "cli"
    run(pedrisk_bin, "replay", *recordings, "--out", str(out))
    want = (out / "table.json").read_text()

    got = pedrisk.dask.replay(client, recordings)
    assert got.table_json == want
    assert len(got.episodes) == len(recordings)

    # Again, and kill one worker's process while it is replaying.
    result = {}

    def batch():
        try:
            result["r"] = pedrisk.dask.replay(client, recordings, config=pedrisk.Config("[risk]\nthreshold = 0.02\n"))
        except BaseException as e:  # noqa: BLE001 - reported below
            result["e"] = e

    pids = client.run(os.getpid)
    t = threading.Thread(target=batch)
    t.start()
    victim = None
    deadline = time.time() + 120
    while victim is None and time.time() < deadline:
        for addr, keys in client.processing().items():
            if keys:
                victim = pids[addr]
                break
        time.sleep(0.05)
    assert victim is not None, "no worker started a task"
    # Let it be in the middle of a recording, then kill it.
    time.sleep(0.5)
    os.kill(victim, signal.SIGKILL)
    t.join(timeout=600)
    assert "e" not in result, result.get("e")
    # The same values written out (another task key, so nothing is reused from the first batch).
    assert result["r"].table_json == want
    assert len(client.scheduler_info()["workers"]) == 1, "the killed worker is gone; the other finished the batch"


def test_dask_evaluate_equals_the_cli(cluster, pedrisk_bin, tmp_path):
    client, _ = cluster
    out = tmp_path / "cli"
    run(pedrisk_bin, "evaluate", "--noise-sigma", "0.1", "--seed", "4", "--out", str(out))
    got = pedrisk.dask.evaluate(client, shards=5, noise_sigma=0.1, seed=4)
    assert got.table_json == (out / "table.json").read_text()
    candidates = [pedrisk.Config.from_toml(f"[risk]\nthreshold = {t}\n") for t in (0.01, 0.02, 0.05)]
    results = pedrisk.dask.evaluate_configs(client, candidates, scenes=["side_left", "crowd"])
    local = [pedrisk.evaluate(scenes=["side_left", "crowd"], config=c) for c in candidates]
    assert [r.table_json for r in results] == [r.table_json for r in local]
