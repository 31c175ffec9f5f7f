# The evaluation grid as an Indexed Job: completion i runs tif-client --shard i/8 against the
# service (through Envoy) and writes its report to a shared volume; the merge Job then combines
# the eight shard outputs (tif-client --merge) into one report, equal to an unsharded run.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: tif-eval-results
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests: {storage: 1Gi}
---
apiVersion: batch/v1
kind: Job
metadata:
  name: tif-eval
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 4
  backoffLimit: 16
  template:
    spec:
      restartPolicy: OnFailure
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: tif-client
          image: tif:latest
          command: ["/usr/local/bin/tif-client"]
          args: ["--flagfile=/usr/share/tif/configs/full.flags",
                 "--policy=/usr/share/tif/policy_3drones.tifp",
                 "--server=tif:50051",
                 "--shard=$(JOB_COMPLETION_INDEX)/8",
                 "--out=/results/shard-$(JOB_COMPLETION_INDEX)",
                 "--pushgateway=pushgateway:9091", "--metrics_address="]
          env:
            - name: JOB_COMPLETION_INDEX
              valueFrom:
                fieldRef:
                  fieldPath: metadata.annotations['batch.kubernetes.io/job-completion-index']
            # tif-client reads its bearer token from TIF_TOKEN: never on the command line.
            - name: TIF_TOKEN
              valueFrom:
                secretKeyRef: {name: tif-client-token, key: token}
          resources:
            requests: {cpu: "1", memory: 256Mi}
            limits: {cpu: "1", memory: 1Gi}
          volumeMounts:
            - {name: results, mountPath: /results}
      volumes:
        - name: results
          persistentVolumeClaim: {claimName: tif-eval-results}
---
# Run after tif-eval completes (kubectl wait --for=condition=complete job/tif-eval).
apiVersion: batch/v1
kind: Job
metadata:
  name: tif-eval-merge
spec:
  template:
    spec:
      restartPolicy: OnFailure
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: merge
          image: tif:latest
          command: ["/usr/local/bin/tif-client"]
          args: ["--merge=/results/shard-0,/results/shard-1,/results/shard-2,/results/shard-3,/results/shard-4,/results/shard-5,/results/shard-6,/results/shard-7",
                 "--out=/results/report"]
          volumeMounts:
            - {name: results, mountPath: /results}
      volumes:
        - name: results
          persistentVolumeClaim: {claimName: tif-eval-results}
