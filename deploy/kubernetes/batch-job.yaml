# An hvs batch on Kubernetes: an Indexed Job runs the shards (one pod per index, the index in
# JOB_COMPLETION_INDEX), then a second Job merges them. Both mount the same volume at /data.
#
#   kubectl apply -f deploy/kubernetes/batch-job.yaml          # the shards
#   kubectl wait --for=condition=complete job/hvs-batch --timeout=6h
#   kubectl apply -f deploy/kubernetes/merge-job.yaml          # the merged report
#
# Change `completions` and the `--shard-count` argument together. The image is built from
# deploy/Containerfile (`podman build -t hvs -f deploy/Containerfile .`); push it where the
# cluster pulls from and set `image`. A pod that is retried resumes: episodes recorded in
# /data/batch are skipped.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: hvs-batch-data
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 2Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: hvs-batch
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: hvs:latest
          args:
            - batch
            - --shard
            - env
            - --shard-count
            - "8"
            - --runs
            - "200"
            - --methods
            - hvs,ibvs,pbvs
            - --jobs
            - "2"
            - --out
            - /data/batch
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
            limits:
              cpu: "2"
              memory: 4Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: hvs-batch-data
