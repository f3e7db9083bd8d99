#!/usr/bin/env bash
# Runs schemathesis against a live API server (the fixture: a store filled with
# generated events) and fails on a 5xx, a response that does not match
# api/openapi.json, or an undocumented status code.
#
#   scripts/schemathesis.sh [MAX_EXAMPLES]
#
# Needs python3; installs schemathesis into a venv under target/ on first use.
# CARGO_TARGET_DIR is honoured.
set -euo pipefail
cd "$(dirname "$0")/.."

max_examples="${1:-${SCHEMATHESIS_MAX_EXAMPLES:-50}}"
target_dir="${CARGO_TARGET_DIR:-target}"
venv="$target_dir/schemathesis-venv"
schemathesis_version="4.32.5"

if [ ! -x "$venv/bin/schemathesis" ]; then
    echo "== installing schemathesis $schemathesis_version into $venv"
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q "schemathesis==$schemathesis_version"
fi

echo "== building the API fixture server"
cargo build --quiet --bin ripley-api-fixture
fixture="$target_dir/debug/ripley-api-fixture"

log="$(mktemp)"
"$fixture" --bind 127.0.0.1:0 --events 2000 >"$log" 2>&1 &
server_pid=$!
cleanup() {
    kill -INT "$server_pid" 2>/dev/null || true
    wait "$server_pid" 2>/dev/null || true
    rm -f "$log"
}
trap cleanup EXIT

base=""
for _ in $(seq 1 100); do
    base="$(sed -n 's/^listening on //p' "$log")"
    [ -n "$base" ] && break
    if ! kill -0 "$server_pid" 2>/dev/null; then
        echo "the fixture server exited:"; cat "$log"; exit 1
    fi
    sleep 0.1
done
[ -n "$base" ] || { echo "the fixture server did not start:"; cat "$log"; exit 1; }
echo "== schemathesis against $base"

# /v1/stream is a WebSocket (tested by tests/api_stream.rs); /metrics is text.
"$venv/bin/schemathesis" --config-file api/schemathesis.toml run api/openapi.json \
    --url "$base" \
    --checks not_a_server_error,status_code_conformance,content_type_conformance,response_schema_conformance \
    --exclude-path /v1/stream \
    --max-examples "$max_examples" \
    --seed 1 \
    --no-color
