#!/usr/bin/env bash
# Report of the Cortex-M7 build of the core: size (text/data/bss), heap
# symbols, worst stack frame (-fstack-usage), against the targets of the
# core issue: text <= 24 KB, no heap, worst frame <= 2 KB.
set -euo pipefail
dir=$1
arm-none-eabi-size -t "$dir"/*.o | tee "$dir/size.txt"
text=$(tail -1 "$dir/size.txt" | awk '{print $1}')
heap=$(arm-none-eabi-nm -u "$dir"/*.o | grep -cE '\b(malloc|calloc|realloc|free)\b' || true)
worst=$(cat "$dir"/*.su | sort -t$'\t' -k2 -n | tail -1)
frame=$(echo "$worst" | awk -F'\t' '{print $2}')
echo "worst stack frame: $worst"
echo "text $text B (target <= 24576), heap symbols $heap (target 0), worst frame $frame B (target <= 2048)"
ok=1
[ "$text" -le 24576 ] || ok=0; [ "$heap" -eq 0 ] || ok=0; [ "$frame" -le 2048 ] || ok=0
[ $ok -eq 1 ] && echo "cross: all targets met" || { echo "cross: a target is missed"; exit 1; }
