#!/usr/bin/env bash
# The dashboard in a real browser (tests/browser/dashboard.test.mjs): starts a server on
# loopback, drives Debian's Chromium at it with playwright-core, saves a screenshot.
#
# The server is `ripley serve` on the demo scenario when the binary has that command
# (camera frames, touch event, question box all checked); otherwise the dashboard
# fixture (examples/dashboard_fixture.rs: cameras, top view and figures only; the
# event and question checks are reported as skipped).
#
# Needs: chromium (Debian's: apt-get install -y chromium), node + npm.
# Env: PORT (default 18089), CHROMIUM (/usr/bin/chromium), SCREENSHOT (docs/dashboard.png).
set -euo pipefail
cd "$(dirname "$0")/.."

PORT="${PORT:-18089}"
CHROMIUM="${CHROMIUM:-/usr/bin/chromium}"
SCREENSHOT="${SCREENSHOT:-docs/dashboard.png}"
TARGET="${CARGO_TARGET_DIR:-target}"
STARTUP_TIMEOUT_S=120

if [ ! -x "$CHROMIUM" ]; then
  echo "browser-test: $CHROMIUM not found (apt-get install -y chromium)" >&2
  exit 1
fi

echo "== browser test: npm packages (playwright-core only; it downloads no browser)"
(cd tests/browser && PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci --no-audit --no-fund --loglevel=error)

cargo build --quiet --bin ripley
WORK="$(mktemp -d)"
SERVER_PID=""
cleanup() {
  if [ -n "$SERVER_PID" ]; then kill "$SERVER_PID" 2>/dev/null || true; wait "$SERVER_PID" 2>/dev/null || true; fi
  rm -rf "$WORK"
}
trap cleanup EXIT

if "$TARGET/debug/ripley" serve --help >/dev/null 2>&1; then
  MODE=serve
  "$TARGET/debug/ripley" serve --bind "127.0.0.1:$PORT" --data-dir "$WORK" >"$WORK/server.log" 2>&1 &
else
  MODE=fixture
  cargo build --quiet --example dashboard_fixture
  "$TARGET/debug/examples/dashboard_fixture" --bind "127.0.0.1:$PORT" >"$WORK/server.log" 2>&1 &
fi
SERVER_PID=$!
echo "== browser test against $MODE (pid $SERVER_PID) on 127.0.0.1:$PORT"

# Wait until the page answers (or the server died).
node -e '
const [url, limit] = [process.argv[1], Number(process.argv[2]) * 1000];
const start = Date.now();
(async function wait() {
  try { const r = await fetch(url); if (r.ok) process.exit(0); } catch (_) {}
  if (Date.now() - start > limit) { console.error(`no answer from ${url}`); process.exit(1); }
  setTimeout(wait, 250);
})();' "http://127.0.0.1:$PORT/" "$STARTUP_TIMEOUT_S" || { cat "$WORK/server.log" >&2; exit 1; }

status=0
RIPLEY_URL="http://127.0.0.1:$PORT" RIPLEY_SERVER="$MODE" CHROMIUM="$CHROMIUM" SCREENSHOT="$SCREENSHOT" \
  node --test --test-reporter=spec tests/browser/dashboard.test.mjs || status=$?
if [ "$status" -ne 0 ]; then
  echo "---- server log (last 40 lines)" >&2
  tail -n 40 "$WORK/server.log" >&2
fi
exit "$status"
