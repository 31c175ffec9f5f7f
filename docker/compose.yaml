# The trust service with Prometheus, a Pushgateway and Grafana, and a one-shot evaluation client.
#   docker compose -f docker/compose.yaml up --build
services:
  tif-server:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: tif:latest
    volumes:
      - detectors:/var/lib/tif
    ports:
      - "50051:50051"
      - "8080:8080"
      - "9464:9464"
    stop_grace_period: 15s
  tif-client:
    image: tif:latest
    depends_on:
      tif-server:
        condition: service_healthy
      pushgateway:
        condition: service_started
    entrypoint: ["/usr/local/bin/tif-client"]
    command: ["--server", "tif-server:50051", "--policy", "/usr/share/tif/policy_3drones.tifp",
              "--pushgateway", "pushgateway:9091", "--metrics_address", "0.0.0.0:9465",
              "--out", "/tmp/report", "--episodes", "10"]
    restart: "no"
  pushgateway:
    image: prom/pushgateway:v1.5.1
    ports:
      - "9091:9091"
  prometheus:
    image: prom/prometheus:v2.42.0
    volumes:
      - ./prometheus/prometheus.yml:/etc/prometheus/prometheus.yml:ro
    ports:
      - "9090:9090"
  grafana:
    image: grafana/grafana:9.5.2
    depends_on: [prometheus]
    volumes:
      - ../dashboards/provisioning/datasources:/etc/grafana/provisioning/datasources:ro
      - ../dashboards/provisioning/dashboards:/etc/grafana/provisioning/dashboards:ro
      - ../dashboards:/var/lib/grafana/dashboards/tif:ro
    ports:
      - "3000:3000"
volumes:
  detectors: {}
