# Scrapes the trust service, the evaluation client while it runs, and the Pushgateway that holds
# the per-scenario results pushed by tif-client.
global:
  scrape_interval: 5s
  evaluation_interval: 15s
scrape_configs:
  - job_name: tif-server
    static_configs:
      - targets: ["tif-server:9464"]
  - job_name: tif-client
    static_configs:
      - targets: ["tif-client:9465"]
  - job_name: pushgateway
    honor_labels: true
    static_configs:
      - targets: ["pushgateway:9091"]
