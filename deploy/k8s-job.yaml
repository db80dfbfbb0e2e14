# A Kubernetes Indexed Job running one shard of a Driveway experiment per completion index.
#
#   kubectl apply -f deploy/k8s-job.yaml
#   kubectl wait --for=condition=complete job/driveway-experiment --timeout=24h
#   then, in any pod with the volume: driveway experiment merge /results --csv /results/all.csv
#
# The image holds the driveway binary and the experiment with its layouts and meshes under
# /work (or mount them); /results is a ReadWriteMany volume all pods share. Set SHARDS and
# completions to the same number.
apiVersion: batch/v1
kind: Job
metadata:
  name: driveway-experiment
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimitPerIndex: 2
  maxFailedIndexes: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: registry.example.com/driveway:latest
          env:
            - name: SHARDS
              value: "16"
          command: ["sh", "-c"]
          # JOB_COMPLETION_INDEX counts from 0; shards from 1.
          args:
            - >-
              driveway experiment /work/experiment.toml
              --shard "$((JOB_COMPLETION_INDEX + 1))/$SHARDS"
              --out /results --jobs 4
          resources:
            requests:
              cpu: "4"
              memory: 2Gi
          volumeMounts:
            - name: results
              mountPath: /results
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: driveway-results
