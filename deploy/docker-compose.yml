# ripley and a Prometheus that scrapes its /metrics.
#   RIPLEY_API_TOKEN=$(openssl rand -hex 24) docker compose -f deploy/docker-compose.yml up -d
# Dashboard: http://localhost:8080/   Prometheus: http://localhost:9090/
name: ripley

services:
  ripley:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    image: ripley:latest
    restart: unless-stopped
    ports:
      - "127.0.0.1:8080:8080"
    environment:
      # Required: the API listens on 0.0.0.0 inside the container.
      RIPLEY_API_TOKEN: ${RIPLEY_API_TOKEN:?set RIPLEY_API_TOKEN}
      RUST_LOG: ${RUST_LOG:-info}
    volumes:
      - ripley-data:/var/lib/ripley
      - /dev:/dev
    # The two cameras of the head (config/v4l-stereo.toml). A `devices:` list would map
    # the nodes that exist when the container starts, so a camera unplugged and plugged
    # back (a new node) would be lost for good; instead /dev is bound in and the device
    # cgroup allows every V4L node (char major 81), present or future. Name the cameras
    # by /dev/v4l/by-path in the config: video0 and video2 can swap after a replug.
    # For the synthetic world instead: command: ["serve", "--bind", "0.0.0.0:8080",
    # "--data-dir", "/var/lib/ripley"] and drop the /dev volume and the rule.
    command: ["serve", "--config", "/etc/ripley/v4l-stereo.toml",
              "--bind", "0.0.0.0:8080", "--data-dir", "/var/lib/ripley"]
    device_cgroup_rules:
      - "c 81:* rmw"
    group_add:
      - video
    read_only: true
    tmpfs:
      - /tmp
    cap_drop:
      - ALL
    security_opt:
      - no-new-privileges:true

  prometheus:
    image: prom/prometheus:v3.5.0
    restart: unless-stopped
    depends_on:
      - ripley
    ports:
      - "127.0.0.1:9090:9090"
    environment:
      RIPLEY_API_TOKEN: ${RIPLEY_API_TOKEN:?set RIPLEY_API_TOKEN}
    volumes:
      - ./prometheus.yml:/etc/prometheus/prometheus.yml:ro
      - prometheus-data:/prometheus
    # The token reaches Prometheus as a file (it reads credentials from files).
    entrypoint:
      - /bin/sh
      - -c
      - >-
        printf '%s' "$$RIPLEY_API_TOKEN" > /prometheus/ripley-token &&
        exec /bin/prometheus --config.file=/etc/prometheus/prometheus.yml
        --storage.tsdb.path=/prometheus --storage.tsdb.retention.time=15d

volumes:
  ripley-data:
  prometheus-data:
