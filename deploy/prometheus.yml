# Example scrape config for ripley's /metrics (Prometheus text format, rendered by
# metrics-exporter-prometheus): per-stage rate, latency histograms, drops, restarts.
global:
  scrape_interval: 5s
  evaluation_interval: 15s

scrape_configs:
  - job_name: ripley
    metrics_path: /metrics
    # Off loopback every ripley route needs the bearer token.
    authorization:
      type: Bearer
      credentials_file: /prometheus/ripley-token
    static_configs:
      - targets: ["ripley:8080"]
        labels:
          robot: ripley
