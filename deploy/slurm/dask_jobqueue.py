"""pedrisk.dask on Slurm through dask-jobqueue (pip install dask-jobqueue):
the scheduler runs here, each Slurm job is one single-threaded worker.

    python deploy/slurm/dask_jobqueue.py recordings.txt 16

For PBS use dask_jobqueue.PBSCluster with the same arguments.
"""

import sys

from dask.distributed import Client
from dask_jobqueue import SLURMCluster

import pedrisk
import pedrisk.dask


def main() -> None:
    recordings = [line.strip() for line in open(sys.argv[1]) if line.strip()]
    workers = int(sys.argv[2]) if len(sys.argv) > 2 else 8
    cluster = SLURMCluster(cores=1, processes=1, memory="4GB", walltime="04:00:00")
    cluster.scale(jobs=workers)
    with Client(cluster) as client:
        result = pedrisk.dask.replay(client, recordings)
    print(result.text)
    with open("table.json", "w") as f:
        f.write(result.table_json or "")
    cluster.close()


if __name__ == "__main__":
    main()
