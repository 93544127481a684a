# A strata study as a Kubernetes Indexed Job: one shard per completion index, each on a GPU
# node. Edit SHARDS (completions, parallelism and the env value together), the image (a build
# of this repository with `strata` on PATH and the study and scene files under /strata) and
# the claim that holds the results, then:
#   kubectl apply -f studies/cluster/kubernetes-shards.yaml
#   kubectl wait --for=condition=complete job/strata-study --timeout=48h
#   kubectl apply -f studies/cluster/kubernetes-merge.yaml
# A pod that fails or is evicted is retried for its index and resumes its shard folder.
apiVersion: batch/v1
kind: Job
metadata:
  name: strata-study
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: strata:latest
          workingDir: /strata
          env:
            - name: SHARDS
              value: "16"
            - name: STUDY
              value: studies/paper.toml
          command: ["/bin/sh", "-c"]
          args:
            - |
              set -eu
              k=$((JOB_COMPLETION_INDEX + 1))
              dir=/results/shard-$k-of-$SHARDS
              resume=""
              if [ -e "$dir/study.json" ]; then resume=--resume; fi
              exec strata study "$STUDY" -o "$dir" --shard "$k/$SHARDS" $resume
          resources:
            limits:
              nvidia.com/gpu: 1
              memory: 32Gi
            requests:
              cpu: "8"
              memory: 16Gi
          volumeMounts:
            - name: results
              mountPath: /results
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: strata-results
