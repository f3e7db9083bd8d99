#!/usr/bin/env bash
# The fault campaign: durability kills, damaged inputs, replay faults, API abuse and
# memory under load, against real `ripley serve` processes. Builds once, then prints one
# line a check (`PASS|FAIL <check> <figure>`) and a summary; exits non-zero if any
# check failed. docs/RELIABILITY.md says what each check stands for and keeps the
# figures of the last run. About 10 minutes on 2 cores after the build.
#
#   scripts/fault-campaign.sh            # CARGO_TARGET_DIR is honoured
set -uo pipefail
cd "$(dirname "$0")/.."
target="${CARGO_TARGET_DIR:-target}"

# Test binaries that stand for a guarantee (docs/RELIABILITY.md links each).
tests=(durability shutdown refused_start replay_restart config_extremes readiness
       supervision api_security api_slow_subscriber frame_memory)
# Library tests of damaged inputs: recordings, store files, colour models, configs.
lib_filters=(camera::replay memory::store vision::colour_model::file config)

echo "building (once) ..."
cargo build --quiet --bin ripley --example fault_campaign --example rss_waves || exit 2
cargo test --quiet --no-run --lib $(printf -- '--test %s ' "${tests[@]}") 2>/dev/null || exit 2

failed=0
# Runs one cargo test selection; prints PASS/FAIL with the tests passed and the time.
run_tests() {
  local check="$1"; shift
  local began log rc passed failures
  began=$(date +%s)
  log=$(mktemp)
  cargo test --quiet "$@" >"$log" 2>&1
  rc=$?
  passed=$(grep -Eo '[0-9]+ passed' "$log" | awk '{s += $1} END {print s + 0}')
  failures=$(grep -Eo '[0-9]+ failed' "$log" | awk '{s += $1} END {print s + 0}')
  if [ "$rc" -eq 0 ]; then
    echo "PASS $check tests_passed=$passed time_s=$(( $(date +%s) - began ))"
  else
    echo "FAIL $check tests_passed=$passed tests_failed=$failures time_s=$(( $(date +%s) - began ))"
    grep -E '^(---- |thread .* panicked)' "$log" | head -5 | sed 's/^/    /'
    failed=$((failed + 1))
  fi
  rm -f "$log"
}

for t in "${tests[@]}"; do
  run_tests "test.$t" --test "$t"
done
run_tests "lib.damaged_inputs" --lib -- "${lib_filters[@]}"

campaign=$(mktemp)
"$target/debug/examples/fault_campaign" --kills 6 --requests 4000 | tee "$campaign"
[ "${PIPESTATUS[0]}" -eq 0 ] || failed=$((failed + 1))
waves=$(mktemp)
"$target/debug/examples/rss_waves" --waves 8 --concurrency 500 >"$waves" 2>&1
waves_rc=$?
sed 's/^/    /' "$waves"
if [ "$waves_rc" -eq 0 ] && ! grep -Eq '5xx [1-9]' "$waves"; then
  echo "PASS memory.request_waves $(grep -E '^ *arenas-1 / ' "$waves" | sed -E 's/.*end x([0-9.]+); growth ([0-9.]+) vs ([0-9.]+) MiB.*/end_vs_glibc_default=\1x growth_mib=\2 glibc_default_growth_mib=\3/')"
else
  echo "FAIL memory.request_waves rc=$waves_rc"
  failed=$((failed + 1))
fi

summary=$(grep '^SUMMARY' "$campaign" | sed 's/^SUMMARY //')
rss_line() { grep -E "^ *$1 +before" "$waves" | sed -E 's/.*before +([0-9.]+).* end +([0-9.]+).*/\1 -> \2 MiB/'; }
echo "SUMMARY $summary"
echo "SUMMARY waves_rss_glibc_default=\"$(rss_line glibc-default)\" waves_rss_one_arena=\"$(rss_line arenas-1)\" checks_failed=$failed"
rm -f "$campaign" "$waves"
[ "$failed" -eq 0 ]
