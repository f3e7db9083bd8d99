# ripley: multi-stage build. Build context is the repository root:
#   docker build -f deploy/Dockerfile -t ripley .
# The builder compiles with Video4Linux support (feature "v4l", which runs bindgen and
# so needs libclang); the runtime is Debian slim with the binary, the config and the
# scenarios, running as a non-root user in the `video` group.

# ---- builder ------------------------------------------------------------------------
FROM rust:1.95-bookworm AS builder
RUN apt-get update \
 && apt-get install -y --no-install-recommends libclang-dev \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
# --locked: the image is built from exactly the dependency versions in Cargo.lock.
RUN cargo build --release --locked --features v4l --bin ripley \
 && strip target/release/ripley

# ---- runtime ------------------------------------------------------------------------
FROM debian:bookworm-slim AS runtime
# curl: the HEALTHCHECK; ca-certificates: nothing here needs TLS out, but curl wants them.
RUN apt-get update \
 && apt-get install -y --no-install-recommends curl ca-certificates \
 && rm -rf /var/lib/apt/lists/*
# A fixed uid so a host directory mounted at /var/lib/ripley can be chowned to it.
# The `video` group (gid 44 on Debian) owns /dev/video*: membership is camera access.
RUN useradd --system --uid 10001 --gid nogroup --groups video \
      --home-dir /var/lib/ripley --shell /usr/sbin/nologin ripley \
 && mkdir -p /var/lib/ripley/models /etc/ripley \
 && chown -R ripley:nogroup /var/lib/ripley
COPY --from=builder /src/target/release/ripley /usr/local/bin/ripley
# The configuration and scenarios; trained colour models live in the data volume
# (/var/lib/ripley/models), written by `ripley train` or POST /v1/models.
COPY config/ /etc/ripley/
USER ripley
WORKDIR /var/lib/ripley
VOLUME ["/var/lib/ripley"]
EXPOSE 8080
# Off loopback the API refuses to start without a bearer token: pass RIPLEY_API_TOKEN.
ENV RUST_LOG=info
HEALTHCHECK --interval=15s --timeout=3s --start-period=20s --retries=3 \
  CMD curl -fsS -H "Authorization: Bearer ${RIPLEY_API_TOKEN}" http://127.0.0.1:8080/v1/health || exit 1
ENTRYPOINT ["/usr/local/bin/ripley"]
# The two USB cameras (config/v4l-stereo.toml: MJPEG, stable device names in its
# comments). For the synthetic world instead, run the image with
#   serve --bind 0.0.0.0:8080 --data-dir /var/lib/ripley
# (no --config: the built-in defaults play the demo scenario).
CMD ["serve", "--config", "/etc/ripley/v4l-stereo.toml", "--bind", "0.0.0.0:8080", "--data-dir", "/var/lib/ripley"]
