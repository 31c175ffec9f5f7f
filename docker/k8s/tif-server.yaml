# The trust service as a StatefulSet: each replica keeps its fitted detectors on its own
# persistent volume (--data_dir) and reloads them on restart. A headless service gives every
# replica a stable DNS name, which Envoy (envoy.yaml) resolves to route by swarm.
apiVersion: v1
kind: Service
metadata:
  name: tif-server-headless
  labels: {app: tif-server}
spec:
  clusterIP: None
  selector: {app: tif-server}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc}
    - {name: http, port: 8080, targetPort: http}
    - {name: metrics, port: 9464, targetPort: metrics}
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: tif-server
  labels: {app: tif-server}
spec:
  serviceName: tif-server-headless
  replicas: 3
  podManagementPolicy: Parallel
  selector:
    matchLabels: {app: tif-server}
  template:
    metadata:
      labels: {app: tif-server}
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
    spec:
      # tif-server drains in-flight calls for --shutdown_grace_s (5 s) after SIGTERM.
      terminationGracePeriodSeconds: 15
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: tif-server
          image: tif:latest
          args: ["--host", "0.0.0.0", "--data_dir", "/var/lib/tif", "--grpc_port", "50051",
                 "--http_port", "8080", "--metrics_port", "9464",
                 "--auth_token_file", "/etc/tif/tokens"]
          ports:
            - {name: grpc, containerPort: 50051}
            - {name: http, containerPort: 8080}
            - {name: metrics, containerPort: 9464}
          # Native gRPC probes against the standard health service: NOT_SERVING until the
          # stored detectors are loaded, and again while draining.
          startupProbe:
            grpc: {port: 50051}
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            grpc: {port: 50051}
            periodSeconds: 5
          livenessProbe:
            grpc: {port: 50051}
            periodSeconds: 10
            failureThreshold: 3
          resources:
            # A fitted LOF on a 60k x 14 baseline takes about 10 MB; fits use up to
            # --fit_threads cores.
            requests: {cpu: "1", memory: 512Mi}
            limits: {cpu: "2", memory: 2Gi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
          volumeMounts:
            - {name: detectors, mountPath: /var/lib/tif}
            - {name: tokens, mountPath: /etc/tif, readOnly: true}
      volumes:
        - name: tokens
          secret: {secretName: tif-tokens}
  volumeClaimTemplates:
    - metadata:
        name: detectors
      spec:
        accessModes: [ReadWriteOnce]
        resources:
          requests: {storage: 1Gi}
