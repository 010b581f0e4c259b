# Merges the shards of deploy/kubernetes/batch-job.yaml into /data/batch (report.md, report.json,
# junit.xml, plots). Exits 1 when a law's success rate is below --min-success.
apiVersion: batch/v1
kind: Job
metadata:
  name: hvs-merge
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: hvs:latest
          args: [merge, /data/batch, --out, /data/batch, --min-success, "0.99"]
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: hvs-batch-data
