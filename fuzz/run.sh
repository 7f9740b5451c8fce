#!/usr/bin/env bash
# fuzz/run.sh BUILD SECONDS: runs every harness in BUILD for SECONDS, each on
# its corpus (fuzz/seeds/<name> plus what earlier runs found, kept in
# BUILD/corpus), and prints executions and findings per harness. Exit 1 on
# any finding; its input is kept in BUILD/findings/<name>/.
set -uo pipefail
build="$1"
seconds="$2"
root="$(cd "$(dirname "$0")/.." && pwd)"
status=0
export LSAN_OPTIONS="suppressions=$root/fuzz/lsan.supp:print_suppressions=0"
printf '%-26s %12s %10s %9s\n' harness executions exec/s findings
for bin in "$build"/fuzz_*; do
  [ -x "$bin" ] || continue
  name="$(basename "$bin")"
  corpus="$build/corpus/$name"
  findings="$build/findings/$name"
  mkdir -p "$corpus" "$findings"
  [ -d "$root/fuzz/seeds/$name" ] && cp -n "$root/fuzz/seeds/$name"/* "$corpus/" 2>/dev/null
  [ "$name" = fuzz_capture ] && "$build/capture_seeds" "$corpus"
  log="$build/$name.log"
  "$bin" "$corpus" -seed="${FUZZ_SEED:-1}" -max_total_time="$seconds" -max_len=65536 -rss_limit_mb=2048 -timeout=20 \
    -print_final_stats=1 -artifact_prefix="$findings/" >"$log" 2>&1
  rc=$?
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo 0)
  rate=$(grep -o 'stat::average_exec_per_sec: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo 0)
  found=$(find "$findings" -type f | wc -l)
  printf '%-26s %12s %10s %9s\n' "$name" "${execs:-0}" "${rate:-0}" "$found"
  if [ "$rc" -ne 0 ] || [ "$found" -ne 0 ]; then
    status=1
    echo "  $name: exit $rc; see $log" >&2
    grep -m 5 -E 'ERROR|runtime error|terminate|SUMMARY' "$log" >&2
  fi
done
exit $status
