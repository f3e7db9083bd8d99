# Sourced by the scripts that test a running service (schemathesis.sh,
# browser-test.sh): builds `ripley` and starts `ripley serve` itself — the command users
# run — on a scenario, with a fresh data directory and a copy of the shipped models (so
# a test that trains and saves cannot overwrite config/models), waits until it is
# ready, and stops it (SIGINT, as Ctrl-C) when the calling script exits.
#
#   source scripts/serve-under-test.sh
#   start_serve            # sets SERVE_BASE (http://127.0.0.1:PORT) and SERVE_LOG
#
# Env: SERVE_SCENARIO (config/scenarios/demo.toml), SERVE_STARTUP_TIMEOUT_S (120),
# CARGO_TARGET_DIR. Needs curl. Call from the repository root.

SERVE_SCENARIO="${SERVE_SCENARIO:-config/scenarios/demo.toml}"
SERVE_STARTUP_TIMEOUT_S="${SERVE_STARTUP_TIMEOUT_S:-120}"
SERVE_BASE=""
SERVE_LOG=""
serve_pid=""
serve_work=""

stop_serve() {
  if [ -n "$serve_pid" ]; then
    kill -INT "$serve_pid" 2>/dev/null || true
    wait "$serve_pid" 2>/dev/null || true
    serve_pid=""
  fi
  if [ -n "$serve_work" ]; then rm -rf "$serve_work"; serve_work=""; fi
}

# The server log's last lines on stderr, after a failure.
serve_log_tail() {
  echo "---- ripley serve log (last ${1:-40} lines)" >&2
  tail -n "${1:-40}" "$SERVE_LOG" >&2
}

start_serve() {
  command -v curl >/dev/null || { echo "curl not found (apt-get install -y curl)" >&2; return 1; }
  echo "== building ripley"
  # As `cargo test` builds it (the same features, dev-dependencies unified), so that after
  # the test suite this is no rebuild; `cargo build --bin ripley` would resolve features
  # without the dev-dependencies and rebuild much of the tree.
  cargo test --quiet --locked --no-run
  serve_work="$(mktemp -d)"
  SERVE_LOG="$serve_work/server.log"
  cp -r config/models "$serve_work/models"
  trap stop_serve EXIT
  RIPLEY__MODELS__DIR="$serve_work/models" "${CARGO_TARGET_DIR:-target}/debug/ripley" serve \
    --scenario "$SERVE_SCENARIO" --bind 127.0.0.1:0 --data-dir "$serve_work/data" \
    >"$SERVE_LOG" 2>&1 &
  serve_pid=$!

  local deadline=$((SECONDS + SERVE_STARTUP_TIMEOUT_S))
  # The line serve prints once it listens: "ripley serving on http://ADDR/ (dashboard), ...".
  until SERVE_BASE="$(sed -n 's|^ripley serving on \(http://[^/ ]*\)/.*|\1|p' "$SERVE_LOG")" && [ -n "$SERVE_BASE" ]; do
    serve_still_starting "$deadline" "listening" || return 1
  done
  # Ready: both cameras deliver, the models are loaded, no stage given up on.
  until curl -fsS -o /dev/null "$SERVE_BASE/v1/ready" 2>/dev/null; do
    serve_still_starting "$deadline" "ready" || return 1
  done
  echo "== ripley serve (pid $serve_pid) ready on $SERVE_BASE, playing $SERVE_SCENARIO"
}

# Waits a moment; fails with the log if serve died or DEADLINE (bash SECONDS) passed
# before it was WHAT.
serve_still_starting() {
  if ! kill -0 "$serve_pid" 2>/dev/null; then
    echo "ripley serve exited before it was $2:" >&2; cat "$SERVE_LOG" >&2; return 1
  fi
  if [ "$SECONDS" -ge "$1" ]; then
    echo "ripley serve was not $2 within ${SERVE_STARTUP_TIMEOUT_S} s" >&2
    [ -n "$SERVE_BASE" ] && { curl -sS "$SERVE_BASE/v1/ready" >&2 || true; echo >&2; }
    serve_log_tail; return 1
  fi
  sleep 0.2
}
