#!/usr/bin/env bash
# Run Cortex-M7 programs under QEMU (mps2-an500, semihosting) and judge
# each: usage  run_m7.sh RESULTS_DIR SPEC...   with SPEC = NAME:ELF:EXPECT:TIMEOUT
# (TIMEOUT: seconds of QEMU's CPU time)
#   EXPECT  tests     a cmocka-style program: its PASSED/FAILED counts, and
#                     every fault, stack overflow or hang is one failure
#                     more, named in one line (in which test it happened)
#           run       a program that must exit 0 (one check: passed 1 or
#                     failed 1, with the fault/overflow/hang/status named)
#           fault | overflow | hang | fail
#                     a harness self-check that must end that way (pass if
#                     it does and the reason line is there)
# Programs run two at a time (M7_JOBS); each leaves RESULTS_DIR/NAME.log and
# RESULTS_DIR/NAME.res ("passed N failed M" and the reason lines).
set -uo pipefail
res=$1; shift
mkdir -p "$res"
QEMU=${QEMU:-qemu-system-arm}
run_one() {
  local name=$1 elf=$2 expect=$3 tmo=$4 log="$res/$1.log" out="$res/$1.res" rc reason="" p f
  # The limit is CPU time (ulimit -t: SIGXCPU), so that a loaded machine
  # does not turn a slow run into a "hang"; wall time 10x that as a backstop
  # (a guest asleep in WFI burns no CPU).
  local t0=$SECONDS
  ( ulimit -t "$tmo"; exec timeout --kill-after=5 $((tmo * 10)) $QEMU -M mps2-an500 -display none \
      -monitor none -serial none -semihosting-config enable=on,target=native -kernel "$elf" \
      >"$log" 2>&1 </dev/null ) 2>/dev/null
  rc=$?
  echo $((SECONDS - t0)) >"$res/$name.time"
  local last; last=$(grep -a '^\[ RUN      \]' "$log" | tail -1 | sed 's/^\[ RUN      \] //')
  local ok; ok=$(grep -ac '^\[       OK \]' "$log")
  local fault; fault=$(grep -a -m1 -E '^M7 (FAULT|STACK OVERFLOW)' "$log")
  local outcome
  case $rc in
    101) outcome=fault ;;
    102) outcome=overflow ;;
    124|137|152) outcome=hang ;;        # timeout, SIGKILL, SIGXCPU
    *) outcome=exit ;;
  esac
  if [ "$expect" = tests ]; then
    p=$(grep -aoE '^\[  PASSED  \] [0-9]+' "$log" | awk '{s+=$NF} END {print s+0}')
    f=$(grep -aoE '^\[  FAILED  \] [0-9]+ test' "$log" | awk '{s+=$(NF-1)} END {print s+0}')
    case $outcome in
      fault|overflow) p=$ok; f=1; reason="$name: $fault (in test ${last:-before the first test})" ;;
      hang) p=$ok; f=1; reason="$name: hang: no exit within ${tmo} s of CPU time (in test ${last:-before the first test})" ;;
      exit)
        if ! grep -aq '^\[  PASSED  \]' "$log"; then p=$ok; f=1; reason="$name: exited with status $rc without a summary"
        elif [ "$rc" -ne "$f" ]; then f=$((f + 1)); reason="$name: exit status $rc, but $f test(s) failed"
        elif [ "$f" -gt 0 ]; then reason="$name: $f test(s) failed: $(grep -a '^\[  FAILED  \] [^0-9]' "$log" | sed 's/^\[  FAILED  \] //' | sort -u | tr '\n' ' ')"
        fi ;;
    esac
  elif [ "$expect" = run ]; then
    p=1; f=0
    case $outcome in
      fault|overflow) p=0; f=1; reason="$name: $fault" ;;
      hang) p=0; f=1; reason="$name: hang: no exit within ${tmo} s of CPU time" ;;
      exit) [ "$rc" -eq 0 ] || { p=0; f=1; reason="$name: exited with status $rc: $(grep -av '^$' "$log" | tail -1)"; } ;;
    esac
  else
    local got=$outcome
    [ "$outcome" = exit ] && [ "$rc" -ne 0 ] && grep -aq '^\[  FAILED  \] 1 test' "$log" && got=fail
    if [ "$got" = "$expect" ] && { [ "$expect" != fault ] && [ "$expect" != overflow ] || [ -n "$fault" ]; }; then
      p=1; f=0
    else
      p=0; f=1; reason="$name: expected the harness to report '$expect', got '$got' (status $rc)"
    fi
    case $got in
      fault|overflow) echo "$name: self-check reported: $fault" >>"$log" ;;
      hang) echo "$name: self-check reported: hang: no exit within ${tmo} s of CPU time" >>"$log" ;;
    esac
  fi
  { echo "passed $p failed $f"; [ -n "$reason" ] && echo "$reason"; } >"$out"
}
export -f run_one
export res QEMU
printf '%s\n' "$@" | tr ':' ' ' | xargs -P "${M7_JOBS:-2}" -L 1 bash -c 'run_one "$@"' _ 2>/dev/null  # (bash's "Killed" notes)
for s in "$@"; do
  n=${s%%:*}
  echo "---- m7: $n ($(cat "$res/$n.time") s wall)"
  grep -avE '^\[ (RUN      |      OK )\]' "$res/$n.log" | tail -n 40
  tail -n +2 "$res/$n.res"
done
