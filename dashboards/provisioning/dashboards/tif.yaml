# Grafana dashboard provisioning: loads the JSON models of dashboards/ (mounted at
# /var/lib/grafana/dashboards/tif in docker/compose.yaml) into a "TIF" folder.
apiVersion: 1
providers:
  - name: tif
    folder: TIF
    type: file
    disableDeletion: true
    allowUiUpdates: false
    updateIntervalSeconds: 30
    options:
      path: /var/lib/grafana/dashboards/tif
