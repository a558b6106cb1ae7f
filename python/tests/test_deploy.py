"""The Slurm array script and the Kubernetes Indexed Job manifest in
deploy/, run here as their schedulers would run them (the environment each
sets), merged, against the unsharded CLI run."""

import os
import pathlib
import subprocess

import pytest

from conftest import REPO, run

yaml = pytest.importorskip("yaml")


def _env(pedrisk_bin: str, **extra: str) -> dict:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("SLURM_", "JOB_COMPLETION", "PEDRISK_SHARD"))}
    env["PATH"] = str(pathlib.Path(pedrisk_bin).parent) + os.pathsep + env["PATH"]
    env.update(extra)
    return env


def test_slurm_array_script(pedrisk_bin, recordings, tmp_path):
    few = recordings[:3]
    lst = tmp_path / "recordings.txt"
    lst.write_text("\n".join(few) + "\n")
    runs = tmp_path / "runs"
    for task in (1, 2):  # --array=1-2
        env = _env(pedrisk_bin, SLURM_ARRAY_TASK_ID=str(task), SLURM_ARRAY_TASK_COUNT="2",
                   SLURM_ARRAY_TASK_MIN="1", SLURM_CPUS_PER_TASK="1")
        subprocess.run(["bash", str(REPO / "deploy/slurm/replay_array.sh"), str(lst), str(runs)], env=env, check=True,
                       stdout=subprocess.DEVNULL)
    run(pedrisk_bin, "merge", str(runs / "shard-1"), str(runs / "shard-2"), "--out", str(runs / "merged"))
    run(pedrisk_bin, "replay", *few, "--out", str(tmp_path / "whole"))
    assert (runs / "merged/table.json").read_bytes() == (tmp_path / "whole/table.json").read_bytes()


def test_kubernetes_indexed_job_manifest(pedrisk_bin, recordings, tmp_path):
    job = yaml.safe_load((REPO / "deploy/kubernetes/indexed-job.yaml").read_text())
    spec = job["spec"]
    container = spec["template"]["spec"]["containers"][0]
    count = {e["name"]: e["value"] for e in container["env"]}["PEDRISK_SHARD_COUNT"]
    assert spec["completionMode"] == "Indexed" and int(count) == spec["completions"]
    few = recordings[:3]
    data = tmp_path / "data"
    data.mkdir()
    (data / "recordings.txt").write_text(" ".join(few) + "\n")
    # Kubernetes turns `$$(` into `$(`; the volume is mounted at /data.
    script = container["args"][0].replace("$$(", "$(").replace("/data", str(data))
    for index in range(int(count)):
        env = _env(pedrisk_bin, JOB_COMPLETION_INDEX=str(index), PEDRISK_SHARD_COUNT=count)
        subprocess.run([*container["command"], script], env=env, check=True, stdout=subprocess.DEVNULL)
    shards = sorted(str(p) for p in (data / "runs").glob("shard-*"))
    assert len(shards) == int(count)
    run(pedrisk_bin, "merge", *shards, "--out", str(tmp_path / "merged"))
    run(pedrisk_bin, "replay", *few, "--out", str(tmp_path / "whole"))
    assert (tmp_path / "merged/table.json").read_bytes() == (tmp_path / "whole/table.json").read_bytes()
