# Joins the shard folders of kubernetes-shards.yaml into /results/merged and writes the
# report; apply it once job/strata-study is complete. The merged folder is derived data:
# a rerun replaces it.
apiVersion: batch/v1
kind: Job
metadata:
  name: strata-study-merge
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: strata:latest
          workingDir: /strata
          command: ["/bin/sh", "-c"]
          args:
            - rm -rf /results/merged && exec strata study merge /results/shard-*-of-16 -o /results/merged
          volumeMounts:
            - name: results
              mountPath: /results
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: strata-results
