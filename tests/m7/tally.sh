#!/usr/bin/env bash
# Sum RESULTS_DIR/*.res ("passed N failed M" + reason lines): print the
# reasons and one "passed N failed M" line; exit status = failures (capped).
set -uo pipefail
p=0; f=0
for r in "$1"/*.res; do
  read -r _ a _ b < "$r"
  p=$((p + a)); f=$((f + b))
  tail -n +2 "$r" | sed 's/^/FAILED: /'
done
echo "passed $p failed $f"
[ "$f" -gt 125 ] && exit 125
exit "$f"
