#!/usr/bin/env bash
# Runs schemathesis against `ripley serve` itself (the demo scenario on the synthetic
# cameras, a fresh data directory: scripts/serve-under-test.sh) and fails on a 5xx, a
# response that does not match api/openapi.json, or an undocumented status code.
#
#   scripts/schemathesis.sh [MAX_EXAMPLES [MORE SCHEMATHESIS ARGUMENTS...]]
#
# Needs python3 and curl; installs schemathesis into a venv under the cargo target
# directory on first use. CARGO_TARGET_DIR is honoured.
set -euo pipefail
cd "$(dirname "$0")/.."

max_examples="${1:-${SCHEMATHESIS_MAX_EXAMPLES:-50}}"
shift $(($# > 0 ? 1 : 0))
target_dir="${CARGO_TARGET_DIR:-target}"
venv="$target_dir/schemathesis-venv"
schemathesis_version="4.32.5"

if [ ! -x "$venv/bin/schemathesis" ]; then
    echo "== installing schemathesis $schemathesis_version into $venv"
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q "schemathesis==$schemathesis_version"
fi

source scripts/serve-under-test.sh
start_serve

echo "== schemathesis against $SERVE_BASE"
# /v1/stream is a WebSocket (tested by tests/api_stream.rs). /v1/calibration/live's POST
# answers 501 (documented) in this default build, which lacks the opencv feature, and
# the not_a_server_error check counts every 5xx; tests/live_calibration.rs drives it
# with the feature.
status=0
"$venv/bin/schemathesis" --config-file api/schemathesis.toml run api/openapi.json \
    --url "$SERVE_BASE" \
    --checks not_a_server_error,status_code_conformance,content_type_conformance,response_schema_conformance \
    --exclude-path /v1/stream \
    --exclude-path /v1/calibration/live \
    --max-examples "$max_examples" \
    --seed 1 \
    --no-color "$@" || status=$?
if [ "$status" -ne 0 ]; then serve_log_tail; fi
exit "$status"
