#!/usr/bin/env bash
# Run one test binary and leave its counts in build/test-results/<name>.txt
# as "passed N failed M".  Understands cmocka's summary lines
# ("[  PASSED  ] N test(s)." / "[  FAILED  ] N test(s)") and aidnav's own
# "passed N failed M" line.  Usage: run_suite.sh NAME CMD [ARGS...]
set -uo pipefail
name=$1; shift
out=$(mktemp)
"$@" 2>&1 | tee "$out"
rc=${PIPESTATUS[0]}
p=$(grep -aoE '\[  PASSED  \] [0-9]+' "$out" | awk '{s+=$NF} END {print s+0}')
f=$(grep -aoE '\[  FAILED  \] [0-9]+ test' "$out" | awk '{s+=$(NF-1)} END {print s+0}')
if own=$(grep -aoE '^passed [0-9]+ failed [0-9]+' "$out" | tail -1) && [ -n "$own" ]; then
  p=$(echo "$own" | awk '{print $2}'); f=$(echo "$own" | awk '{print $4}')
fi
if [ "$rc" -ne 0 ] && [ "$f" -eq 0 ]; then f=1; echo "$name: exited with status $rc"; fi
mkdir -p build/test-results
echo "passed $p failed $f" > "build/test-results/$name.txt"
rm -f "$out"
exit "$rc"
