# A Kubernetes Indexed Job: pod i replays shard i+1 of N of the recordings on
# a shared volume (`--shard auto` reads JOB_COMPLETION_INDEX, which
# Kubernetes sets, and PEDRISK_SHARD_COUNT, which must equal `completions`;
# `$$(` is how a manifest writes the shell's `$(`).
# When the job is complete, merge the shards (one more pod, or anywhere that
# mounts the volume):
#   pedrisk merge /data/runs/shard-* --out /data/runs/merged
apiVersion: batch/v1
kind: Job
metadata:
  name: pedrisk-replay
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: replay
          image: pedrisk:latest   # a build of this repository with `pedrisk` on the PATH
          env:
            - name: PEDRISK_SHARD_COUNT
              value: "8"          # = completions
          command: ["sh", "-c"]
          args:
            - >-
              pedrisk replay $$(cat /data/recordings.txt) --shard auto --threads 2
              --out /data/runs/shard-$JOB_COMPLETION_INDEX
          resources:
            requests: { cpu: "2", memory: 4Gi }
          volumeMounts:
            - { name: data, mountPath: /data }
      volumes:
        - name: data
          persistentVolumeClaim: { claimName: pedrisk-data }
