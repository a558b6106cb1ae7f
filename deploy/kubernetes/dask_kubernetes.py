"""pedrisk.dask on Kubernetes through dask-kubernetes' operator
(pip install dask-kubernetes; the operator installed in the cluster). The
image must have the pedrisk Python package and the recordings' volume.

    python deploy/kubernetes/dask_kubernetes.py recordings.txt 8
"""

import sys

from dask.distributed import Client
from dask_kubernetes.operator import KubeCluster

import pedrisk.dask


def main() -> None:
    recordings = [line.strip() for line in open(sys.argv[1]) if line.strip()]
    workers = int(sys.argv[2]) if len(sys.argv) > 2 else 8
    with KubeCluster(name="pedrisk", image="pedrisk:latest", n_workers=workers,
                     resources={"requests": {"cpu": "1", "memory": "4Gi"}}) as cluster, Client(cluster) as client:
        result = pedrisk.dask.replay(client, recordings)
    print(result.text)


if __name__ == "__main__":
    main()
