#!/usr/bin/env bash
# The dashboard in a real browser (tests/browser/dashboard.test.mjs): starts `ripley
# serve` on the demo scenario (scripts/serve-under-test.sh), drives Debian's Chromium at
# it with playwright-core — camera frames, the top view, a touch on the timeline, the
# question box, the rig line and the calibrate panel, the train panel — and saves a
# screenshot.
#
# Needs: chromium (Debian's: apt-get install -y chromium), node + npm, curl.
# Env: CHROMIUM (/usr/bin/chromium), SCREENSHOT (docs/dashboard.png), CARGO_TARGET_DIR.
set -euo pipefail
cd "$(dirname "$0")/.."

CHROMIUM="${CHROMIUM:-/usr/bin/chromium}"
SCREENSHOT="${SCREENSHOT:-docs/dashboard.png}"

if [ ! -x "$CHROMIUM" ]; then
  echo "browser-test: $CHROMIUM not found (apt-get install -y chromium)" >&2
  exit 1
fi

echo "== browser test: npm packages (playwright-core only; it downloads no browser)"
(cd tests/browser && PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci --no-audit --no-fund --loglevel=error)

source scripts/serve-under-test.sh
start_serve

status=0
RIPLEY_URL="$SERVE_BASE" CHROMIUM="$CHROMIUM" SCREENSHOT="$SCREENSHOT" \
  node --test --test-reporter=spec tests/browser/dashboard.test.mjs || status=$?
if [ "$status" -ne 0 ]; then serve_log_tail; fi
exit "$status"
