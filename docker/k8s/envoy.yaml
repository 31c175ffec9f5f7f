# Envoy in front of the replicas: gRPC needs L7 balancing (one HTTP/2 connection carries many
# calls), and every call of a swarm must reach the replica that holds its detectors and recovery
# state. tif-client sends the swarm in the x-tif-swarm header (client/trust_client.h); Envoy
# hashes it onto a ring of the replicas found through the headless service.
apiVersion: v1
kind: ConfigMap
metadata:
  name: tif-envoy
data:
  envoy.yaml: |
    static_resources:
      listeners:
        - name: grpc
          address:
            socket_address: {address: 0.0.0.0, port_value: 50051}
          filter_chains:
            - filters:
                - name: envoy.filters.network.http_connection_manager
                  typed_config:
                    "@type": type.googleapis.com/envoy.extensions.filters.network.http_connection_manager.v3.HttpConnectionManager
                    stat_prefix: tif
                    codec_type: HTTP2
                    stream_idle_timeout: 0s
                    route_config:
                      name: tif
                      virtual_hosts:
                        - name: tif
                          domains: ["*"]
                          routes:
                            - match: {prefix: "/"}
                              route:
                                cluster: tif-server
                                timeout: 0s
                                hash_policy:
                                  - header: {header_name: x-tif-swarm}
                    http_filters:
                      - name: envoy.filters.http.router
                        typed_config:
                          "@type": type.googleapis.com/envoy.extensions.filters.http.router.v3.Router
      clusters:
        - name: tif-server
          type: STRICT_DNS
          dns_refresh_rate: 5s
          lb_policy: RING_HASH
          ring_hash_lb_config: {minimum_ring_size: 1024}
          typed_extension_protocol_options:
            envoy.extensions.upstreams.http.v3.HttpProtocolOptions:
              "@type": type.googleapis.com/envoy.extensions.upstreams.http.v3.HttpProtocolOptions
              explicit_http_config:
                http2_protocol_options: {}
          health_checks:
            - timeout: 2s
              interval: 5s
              unhealthy_threshold: 2
              healthy_threshold: 1
              grpc_health_check: {}
          load_assignment:
            cluster_name: tif-server
            endpoints:
              - lb_endpoints:
                  - endpoint:
                      address:
                        socket_address:
                          address: tif-server-headless.default.svc.cluster.local
                          port_value: 50051
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: tif-envoy
  labels: {app: tif-envoy}
spec:
  replicas: 2
  selector:
    matchLabels: {app: tif-envoy}
  template:
    metadata:
      labels: {app: tif-envoy}
    spec:
      containers:
        - name: envoy
          image: envoyproxy/envoy:v1.27-latest
          args: ["-c", "/etc/envoy/envoy.yaml"]
          ports:
            - {name: grpc, containerPort: 50051}
          readinessProbe:
            tcpSocket: {port: 50051}
            periodSeconds: 5
          resources:
            requests: {cpu: 250m, memory: 64Mi}
            limits: {cpu: "1", memory: 256Mi}
          volumeMounts:
            - {name: config, mountPath: /etc/envoy, readOnly: true}
      volumes:
        - name: config
          configMap: {name: tif-envoy}
---
# What clients and simulators connect to: tif:50051.
apiVersion: v1
kind: Service
metadata:
  name: tif
spec:
  selector: {app: tif-envoy}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc}
