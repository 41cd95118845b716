# Monte Carlo sweep as a Kubernetes Indexed Job: pod i of N runs
# `orchestrator sweep ... --shards N`, which reads JOB_COMPLETION_INDEX and
# writes /data/robustness/shard-IIII-of-NNNN/ on a shared ReadWriteMany
# volume; the merge Job waits for every shard's sweep.json (written last)
# and writes /data/robustness/merged/.
#
#   kubectl create configmap quadpipe-sweep-spec --from-file=sweeps/robustness.toml
#   kubectl apply -f deploy/k8s/sweep-job.yaml
#   kubectl wait --for=condition=complete --timeout=2h job/quadpipe-merge
#
# The image is one with the `orchestrator` binary on its PATH (build it from
# this repository: `cargo build --release -p orchestrator`). Keep
# `completions`, `--shards` and SHARDS equal.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: quadpipe-results
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 1Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: quadpipe-sweep
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimit: 4
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: sweep
          image: quadpipe/orchestrator:latest
          command:
            - orchestrator
            - sweep
            - /spec/robustness.toml
            - --out
            - /data/robustness
            - --shards
            - "16"
            - --jobs
            - "2"
            - --no-plots
          resources:
            requests: { cpu: "2", memory: 512Mi }
            limits: { cpu: "2", memory: 1Gi }
          volumeMounts:
            - { name: data, mountPath: /data }
            - { name: spec, mountPath: /spec, readOnly: true }
      volumes:
        - name: data
          persistentVolumeClaim: { claimName: quadpipe-results }
        - name: spec
          configMap: { name: quadpipe-sweep-spec }
---
apiVersion: batch/v1
kind: Job
metadata:
  name: quadpipe-merge
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: quadpipe/orchestrator:latest
          env:
            - { name: SHARDS, value: "16" }
          command:
            - sh
            - -c
            - |
              until [ "$(ls /data/robustness/shard-*/sweep.json 2>/dev/null | wc -l)" -ge "$SHARDS" ]; do sleep 10; done
              exec orchestrator merge /data/robustness --out /data/robustness/merged
          volumeMounts:
            - { name: data, mountPath: /data }
      volumes:
        - name: data
          persistentVolumeClaim: { claimName: quadpipe-results }
