# A dh sweep as a Kubernetes Indexed Job: one shard per completion index, outputs on a
# shared volume, then a merge Job.
#
#   kubectl apply -f deploy/kubernetes/sweep-job.yaml
#   kubectl wait --for=condition=complete job/dh-sweep-merge --timeout=24h
#   kubectl cp ... (or mount the volume) to read /out/sweep
#
# Before applying, edit:
#   - SHARDS in the ConfigMap and `completions` of the Job dh-sweep: the same number;
#   - SWEEP_ARGS: the arguments of `dh sweep` (split at spaces, so no argument may hold a
#     space; mount a scenario file for anything longer);
#   - `image`: an image with the `dh` binary on PATH and /bin/sh (e.g. a Debian slim image
#     with `cargo install --path dh-cli` copied in);
#   - the volume: a ReadWriteMany claim that every pod can mount (NFS, CephFS, ...).
#
# Pod with completion index I (0-based) runs shard K = I + 1:
#   dh -q -j 1 sweep $SWEEP_ARGS --shard K/SHARDS --out /out/shard-K
# A shard some of whose runs failed (dh exits 1 after writing its files, the rows hold the
# errors) completes; bad input (exit 2) fails alike in every pod. The merge Job waits (init
# container) until every shard has written sweep.json, then runs
#   dh -q merge /out/shard-1 ... /out/shard-SHARDS --out /out/sweep
# which refuses shards of another sweep (stale files on the volume) or a missing one.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: dh-sweep-out
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 10Gi
---
apiVersion: v1
kind: ConfigMap
metadata:
  name: dh-sweep
data:
  SHARDS: "4"
  SWEEP_ARGS: >-
    paper-250kg --vary plant.mass=200:600:21 --vary plant.bulk_modulus=7e8:1.4e9:8
---
apiVersion: batch/v1
kind: Job
metadata:
  name: dh-sweep
spec:
  completionMode: Indexed
  completions: 4          # = SHARDS
  parallelism: 4
  backoffLimit: 4
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: dh:latest
          envFrom:
            - configMapRef:
                name: dh-sweep
          command: ["/bin/sh", "-c"]
          args:
            - |
              k=$((JOB_COMPLETION_INDEX + 1))
              out=/out/shard-$k
              rc=0
              dh -q -j 1 sweep $SWEEP_ARGS --shard "$k/$SHARDS" --out "$out" || rc=$?
              if [ "$rc" -eq 1 ] && [ -f "$out/sweep.json" ]; then
                echo "shard $k/$SHARDS: some runs failed, see $out/sweep.csv" >&2
                rc=0
              fi
              exit "$rc"
          resources:
            requests:
              cpu: "1"
              memory: 512Mi
          volumeMounts:
            - name: out
              mountPath: /out
      volumes:
        - name: out
          persistentVolumeClaim:
            claimName: dh-sweep-out
---
apiVersion: batch/v1
kind: Job
metadata:
  name: dh-sweep-merge
spec:
  backoffLimit: 2
  activeDeadlineSeconds: 86400   # give up if the shards are not all there within a day
  template:
    spec:
      restartPolicy: Never
      initContainers:
        - name: wait-for-shards
          image: dh:latest
          envFrom:
            - configMapRef:
                name: dh-sweep
          command: ["/bin/sh", "-c"]
          args:
            - |
              k=1
              while [ "$k" -le "$SHARDS" ]; do
                if [ -f "/out/shard-$k/sweep.json" ]; then k=$((k + 1)); else sleep 10; fi
              done
          volumeMounts:
            - name: out
              mountPath: /out
      containers:
        - name: merge
          image: dh:latest
          envFrom:
            - configMapRef:
                name: dh-sweep
          command: ["/bin/sh", "-c"]
          args:
            - |
              dirs=""
              k=1
              while [ "$k" -le "$SHARDS" ]; do dirs="$dirs /out/shard-$k"; k=$((k + 1)); done
              exec dh -q merge $dirs --out /out/sweep
          volumeMounts:
            - name: out
              mountPath: /out
      volumes:
        - name: out
          persistentVolumeClaim:
            claimName: dh-sweep-out
