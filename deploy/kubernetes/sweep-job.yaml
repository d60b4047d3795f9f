# A dh sweep as a Kubernetes Indexed Job: one shard per completion index, outputs on a
# shared volume under /out/RUN, then a merge Job.
#
#   kubectl apply -f deploy/kubernetes/sweep-job.yaml
#   # wait until the merge Job has ended, completed or failed:
#   until kubectl get job/dh-sweep-merge \
#       -o jsonpath='{.status.conditions[?(@.status=="True")].type}' |
#       grep -qwE 'Complete|Failed'; do sleep 30; done
#   kubectl logs job/dh-sweep-merge --all-containers   # what happened
#   kubectl cp ... (or mount the volume) to read /out/RUN/sweep
#
# Before applying, edit:
#   - RUN in the ConfigMap: a new name for every submission (outputs go to /out/RUN/);
#   - SHARDS in the ConfigMap and `completions` of the Job dh-sweep: the same number;
#   - SWEEP_ARGS: the arguments of `dh sweep` (split at spaces, so no argument may hold a
#     space; mount a scenario file for anything longer);
#   - BACKOFF_LIMIT in the ConfigMap and `backoffLimit` of the Job dh-sweep: the same number;
#   - WAIT_SECONDS: how long the merge waits for the shards at most;
#   - `image`: an image with the `dh` binary on PATH and /bin/sh (e.g. a Debian slim image
#     with `cargo install --path dh-cli` copied in);
#   - the volume: a ReadWriteMany claim that every pod can mount (NFS, CephFS, ...).
# Jobs are not rerun by `kubectl apply` while they exist: delete them before the next
# submission (`kubectl delete job dh-sweep dh-sweep-merge`; the volume keeps its files).
#
# Every pod first checks /out/RUN/submission (written by the first pod to get there):
# SHARDS and SWEEP_ARGS of another sweep there mean RUN was used before, and the pod stops
# with exit 2 and an error naming RUN (a RUN reused for the same sweep is not told apart:
# its old shards and failure markers count as this submission's). SWEEP_ARGS may not hold --out or
# --shard in any spelling dh takes (--out=DIR, -o DIR, -oDIR, -qo DIR, --shard=K/N; this Job
# sets both for every shard): every pod, the merge's too, stops with
# exit 2 and an error naming the argument. Pod with completion
# index I (0-based) runs shard K = I + 1:
#   dh -q -j 1 sweep $SWEEP_ARGS --shard K/SHARDS --out /out/RUN/shard-K
# A shard some of whose runs failed (dh exits 1 after writing its files, the rows hold the
# errors) completes; bad input (exit 2) fails alike in every pod, and the Job at once (its
# podFailurePolicy, Kubernetes >= 1.26). A shard that fails otherwise writes a marker
# /out/RUN/failed/shard-K.POD and is retried by the Job, up to backoffLimit failures in all.
#
# The merge Job waits (init container) until every shard has written sweep.json, and gives
# up (exit 3, the message says why) when a shard failed with exit 2, when more than
# BACKOFF_LIMIT shard pods failed (the Job dh-sweep has failed), or after WAIT_SECONDS. It
# then runs
#   dh -q merge /out/RUN/shard-1 ... /out/RUN/shard-SHARDS --out /out/RUN/sweep
# A merge that exits 1 (some runs failed, files written) completes, and its log says so.
#
# No time limit per shard (no activeDeadlineSeconds) and no resumption: a new RUN runs
# every shard again (docs/cli.md, "On a cluster", says how to reuse finished shards).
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
  RUN: "robust-1"
  SHARDS: "4"
  SWEEP_ARGS: >-
    paper-250kg --vary plant.mass=200:600:21 --vary plant.bulk_modulus=7e8:1.4e9:8
  BACKOFF_LIMIT: "4"
  WAIT_SECONDS: "86400"
---
apiVersion: batch/v1
kind: Job
metadata:
  name: dh-sweep
spec:
  completionMode: Indexed
  completions: 4          # = SHARDS
  parallelism: 4
  backoffLimit: 4         # = BACKOFF_LIMIT
  podFailurePolicy:
    rules:
      - action: FailJob   # bad input, or RUN used by another sweep: a retry fails alike
        onExitCodes:
          operator: In
          values: [2]
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: dh:latest
          envFrom:
            - configMapRef:
                name: dh-sweep
          env:
            - name: POD_NAME
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
          command: ["/bin/sh", "-c"]
          args:
            - |
              run=/out/$RUN
              record="$SHARDS $SWEEP_ARGS"
              set -f
              for a in $SWEEP_ARGS; do
                # Every spelling dh takes: --out[=]DIR, -o[=]DIR, -oDIR, -qo DIR, -qoDIR,
                # --shard[=]K/N (-s and -j take the rest of their word: -jo is -j o).
                w=
                case "$a" in
                  --out | --out=* | --shard | --shard=*) w=$a ;;
                  --*) ;;
                  -?*)
                    r=${a#-}
                    while [ -n "$r" ]; do
                      case "$r" in
                        o*) w=$a; break ;;
                        [qhV]*) r=${r#?} ;;
                        *) break ;;
                      esac
                    done
                    ;;
                esac
                if [ -n "$w" ]; then
                  echo "error: \`$a\` in SWEEP_ARGS: this Job sets --out (/out/RUN/shard-K) and --shard (K/SHARDS) of every shard itself; remove it from the ConfigMap dh-sweep" >&2
                  exit 2
                fi
              done
              set +f
              mkdir -p "$run/failed"
              if [ ! -f "$run/submission" ]; then
                printf '%s\n' "$record" >"$run/submission.$POD_NAME"
                ln "$run/submission.$POD_NAME" "$run/submission" 2>/dev/null || true
                rm -f "$run/submission.$POD_NAME"
              fi
              if [ "$(cat "$run/submission")" != "$record" ]; then
                echo "error: RUN \`$RUN\` holds another sweep (\`$(cat "$run/submission")\`): set a new RUN in the ConfigMap dh-sweep" >&2
                exit 2
              fi
              k=$((JOB_COMPLETION_INDEX + 1))
              out=$run/shard-$k
              rc=0
              set -f    # SWEEP_ARGS is split at spaces, never expanded as a pattern
              dh -q -j 1 sweep $SWEEP_ARGS --shard "$k/$SHARDS" --out "$out" || rc=$?
              if [ "$rc" -eq 1 ] && [ -f "$out/sweep.json" ]; then
                echo "shard $k/$SHARDS: some runs failed, see $out/sweep.csv" >&2
                rc=0
              fi
              if [ "$rc" -ne 0 ]; then
                echo "exit $rc at $(date -u +%Y-%m-%dT%H:%M:%SZ)" >"$run/failed/shard-$k.$POD_NAME"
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
  backoffLimit: 0         # a merge that gave up or was refused would do so again
  template:
    spec:
      restartPolicy: Never
      initContainers:
        - name: wait-for-shards
          image: dh:latest
          envFrom:
            - configMapRef:
                name: dh-sweep
          env:
            - name: POD_NAME
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
          command: ["/bin/sh", "-c"]
          args:
            - |
              run=/out/$RUN
              record="$SHARDS $SWEEP_ARGS"
              set -f
              for a in $SWEEP_ARGS; do
                # Every spelling dh takes: --out[=]DIR, -o[=]DIR, -oDIR, -qo DIR, -qoDIR,
                # --shard[=]K/N (-s and -j take the rest of their word: -jo is -j o).
                w=
                case "$a" in
                  --out | --out=* | --shard | --shard=*) w=$a ;;
                  --*) ;;
                  -?*)
                    r=${a#-}
                    while [ -n "$r" ]; do
                      case "$r" in
                        o*) w=$a; break ;;
                        [qhV]*) r=${r#?} ;;
                        *) break ;;
                      esac
                    done
                    ;;
                esac
                if [ -n "$w" ]; then
                  echo "error: \`$a\` in SWEEP_ARGS: this Job sets --out (/out/RUN/shard-K) and --shard (K/SHARDS) of every shard itself; remove it from the ConfigMap dh-sweep" >&2
                  exit 2
                fi
              done
              set +f
              mkdir -p "$run/failed"
              if [ ! -f "$run/submission" ]; then
                printf '%s\n' "$record" >"$run/submission.$POD_NAME"
                ln "$run/submission.$POD_NAME" "$run/submission" 2>/dev/null || true
                rm -f "$run/submission.$POD_NAME"
              fi
              if [ "$(cat "$run/submission")" != "$record" ]; then
                echo "error: RUN \`$RUN\` holds another sweep (\`$(cat "$run/submission")\`): set a new RUN in the ConfigMap dh-sweep" >&2
                exit 2
              fi
              waited=0
              k=1
              while [ "$k" -le "$SHARDS" ]; do
                if [ -f "$run/shard-$k/sweep.json" ]; then k=$((k + 1)); continue; fi
                bad=$(grep -l '^exit 2 ' "$run"/failed/shard-* 2>/dev/null | head -n 1)
                if [ -n "$bad" ]; then
                  echo "giving up: a shard failed with exit 2, bad input (${bad#"$run"/}: $(cat "$bad")); see kubectl logs job/dh-sweep" >&2
                  exit 3
                fi
                failures=$(find "$run/failed" -type f | wc -l)
                if [ "$failures" -gt "$BACKOFF_LIMIT" ]; then
                  echo "giving up: $failures shard pods failed, more than BACKOFF_LIMIT $BACKOFF_LIMIT: the Job dh-sweep has failed; see $run/failed/ and kubectl describe job dh-sweep" >&2
                  exit 3
                fi
                if [ "$waited" -ge "$WAIT_SECONDS" ]; then
                  echo "giving up: shard $k/$SHARDS has not finished within WAIT_SECONDS $WAIT_SECONDS s" >&2
                  exit 3
                fi
                sleep 10
                waited=$((waited + 10))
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
              run=/out/$RUN
              dirs=""
              k=1
              while [ "$k" -le "$SHARDS" ]; do dirs="$dirs $run/shard-$k"; k=$((k + 1)); done
              rc=0
              dh -q merge $dirs --out "$run/sweep" || rc=$?
              if [ "$rc" -eq 1 ] && [ -f "$run/sweep/sweep.json" ]; then
                echo "merged into $run/sweep; some runs failed, see the error column of $run/sweep/sweep.csv" >&2
                rc=0
              elif [ "$rc" -eq 0 ]; then
                echo "merged into $run/sweep" >&2
              fi
              exit "$rc"
          volumeMounts:
            - name: out
              mountPath: /out
      volumes:
        - name: out
          persistentVolumeClaim:
            claimName: dh-sweep-out
