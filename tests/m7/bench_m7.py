#!/usr/bin/env python3
"""make bench-m7: run tests/m7/bench_m7.c under qemu-system-arm -icount for
the -Os and the -O2 build of the core, add the core's text/data/bss
(arm-none-eabi-size) and the largest -fstack-usage frames, print a table
and write build/bench/m7.json.

Usage: bench_m7.py --elf-os E --elf-o2 E --lib-os A --lib-o2 A --su-dir D --out J
Every figure is measured here; nothing is typed in."""
import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

SHIFT = 6


def run_bench(elf):
    cmd = ["qemu-system-arm", "-M", "mps2-an500", "-display", "none", "-monitor", "none",
           "-serial", "none", "-icount", f"shift={SHIFT},align=off,sleep=off",
           "-semihosting-config", "enable=on,target=native", "-kernel", elf]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=1200)
    out = {}
    for line in p.stdout.splitlines():
        f = line.split()
        if len(f) >= 3 and f[0] == "BENCH":
            out[f[1]] = [float(x) for x in f[2:]]
    if p.returncode != 0 or "ticks_per_insn" not in out:
        sys.exit(f"bench-m7: {elf}: status {p.returncode}: {(p.stdout + p.stderr).strip()[-400:]}")
    return out


def sizes(lib):
    p = subprocess.run(["arm-none-eabi-size", "-t", lib], capture_output=True, text=True, check=True)
    rows = {}
    for line in p.stdout.splitlines()[1:]:
        f = line.split()
        name = "total" if "(TOTALS)" in line else re.sub(r"\s*\(ex .*\)$", "", " ".join(f[5:]))
        rows[name] = {"text": int(f[0]), "data": int(f[1]), "bss": int(f[2])}
    return rows


def stack_usage(su_dir):
    frames = []
    for su in Path(su_dir).glob("*.su"):
        for line in su.read_text().splitlines():
            loc, size, kind = line.rsplit("\t", 2)
            frames.append((int(size), loc.split(":")[-1], su.stem, kind))
    frames.sort(reverse=True)
    return [{"bytes": b, "function": f, "unit": u, "kind": k} for b, f, u, k in frames[:5]]


def per_build(r):
    res = {"ticks_per_insn": r["ticks_per_insn"][0], "clock_overhead_insn": r["clock_overhead_insn"][0],
           "missions": {}, "stack_bytes": {}}
    for key, v in r.items():
        m = re.match(r"(\w+)\.insn\.(\w+)$", key)
        if m:
            res["missions"].setdefault(m.group(1), {}).setdefault("insn_per_call", {})[m.group(2)] = {
                "insn_total": round(v[0]), "calls": int(v[1]), "insn_per_call": round(v[0] / v[1], 1)}
        m = re.match(r"(\w+)\.(steps|records|smoothed)$", key)
        if m:
            res["missions"].setdefault(m.group(1), {})[m.group(2)] = int(v[0])
        m = re.match(r"stack\.(\w+)$", key)
        if m:
            res["stack_bytes"][m.group(1)] = int(v[0])
    for name, m in res["missions"].items():
        c = m["insn_per_call"]
        sensor = sum(c[k]["insn_total"] for k in ("attitude", "heading", "dvl", "depth", "fix") if k in c)
        m["insn_per_filter_step"] = round(sensor / m["steps"])
        m["insn_per_smoothed_record"] = round(c["smooth"]["insn_total"] / m["smoothed"])
    res["stack_worst"] = max(res["stack_bytes"].items(), key=lambda kv: kv[1])
    return res


def main():
    ap = argparse.ArgumentParser()
    for a in ("elf-os", "elf-o2", "lib-os", "lib-o2", "su-dir", "su-dir-o2", "out"):
        ap.add_argument("--" + a, required=True)
    a = ap.parse_args()
    doc = {"what": "the core (lib/) on an emulated Cortex-M7 (qemu-system-arm -M mps2-an500, "
                   "-mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard, strict core flags, -ffp-contract=off)",
           "instruction_counting": f"qemu -icount shift={SHIFT}: the CMSDK dual timer counts virtual time, "
                                   "which advances a fixed 2^shift ns per guest instruction; ticks per instruction "
                                   "measured on a loop of known length; guest instructions, not cycles (QEMU models "
                                   "no pipeline, caches or FPU latencies)",
           "stack_measurement": "painted: the main stack is filled with a pattern, after each call the deepest "
                                "overwritten word below the caller's sp gives the bytes the call used",
           "missions": "tests/m7/ident_samples.h: 'paper' (1600 s, 16 001 steps), 'paths' (outlier, fix jump + "
                       "gate recovery, logging gap, no bottom lock)",
           "builds": {}}
    for opt, elf, lib, su in (("Os", a.elf_os, a.lib_os, a.su_dir), ("O2", a.elf_o2, a.lib_o2, a.su_dir_o2)):
        b = per_build(run_bench(elf))
        b["size"] = sizes(lib)
        b["largest_frames"] = stack_usage(su)
        doc["builds"][opt] = b
    os_, o2 = doc["builds"]["Os"], doc["builds"]["O2"]
    po, p2 = os_["missions"]["paper"], o2["missions"]["paper"]
    doc["tradeoff"] = {
        "insn_per_filter_step": {"Os": po["insn_per_filter_step"], "O2": p2["insn_per_filter_step"]},
        "insn_per_smoothed_record": {"Os": po["insn_per_smoothed_record"], "O2": p2["insn_per_smoothed_record"]},
        "core_text_bytes": {"Os": os_["size"]["total"]["text"], "O2": o2["size"]["total"]["text"]},
        "stack_worst_bytes": {"Os": os_["stack_worst"][1], "O2": o2["stack_worst"][1]},
        "O2_vs_Os": {
            "filter_step_insn_ratio": round(p2["insn_per_filter_step"] / po["insn_per_filter_step"], 3),
            "smoothed_record_insn_ratio": round(p2["insn_per_smoothed_record"] / po["insn_per_smoothed_record"], 3),
            "text_ratio": round(o2["size"]["total"]["text"] / os_["size"]["total"]["text"], 3)},
        "stack_bytes_per_call": {k: {"Os": os_["stack_bytes"][k], "O2": o2["stack_bytes"].get(k)}
                                 for k in os_["stack_bytes"]}}
    t = doc["tradeoff"]
    r = t["O2_vs_Os"]
    # the trade-off in words, from the figures above (nothing typed in)
    t["summary"] = (
        f"-O2 takes {100 * (1 - r['filter_step_insn_ratio']):.0f} % fewer instructions per filter step "
        f"({t['insn_per_filter_step']['O2']} against {t['insn_per_filter_step']['Os']}) and "
        f"{100 * (1 - r['smoothed_record_insn_ratio']):.0f} % fewer per smoothed record "
        f"({t['insn_per_smoothed_record']['O2']} against {t['insn_per_smoothed_record']['Os']}) "
        f"for {r['text_ratio']:.2f} times the code ({t['core_text_bytes']['O2']} against "
        f"{t['core_text_bytes']['Os']} bytes of text); worst painted stack "
        f"{t['stack_worst_bytes']['O2']} against {t['stack_worst_bytes']['Os']} bytes "
        f"({o2['stack_worst'][0]} / {os_['stack_worst'][0]}).")
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(doc, indent=2) + "\n")
    print(f"{'':34} {'-Os':>10} {'-O2':>10}")
    for k in ("insn_per_filter_step", "insn_per_smoothed_record", "core_text_bytes", "stack_worst_bytes"):
        print(f"{k:34} {t[k]['Os']:>10} {t[k]['O2']:>10}")
    print("stack high-water per call (-Os / -O2, bytes):")
    for k in os_["stack_bytes"]:
        print(f"  {k:32} {os_['stack_bytes'][k]:>10} {o2['stack_bytes'][k]:>10}")
    print("insn per call, paper mission (-Os / -O2):")
    for k, v in po["insn_per_call"].items():
        print(f"  {k:32} {v['insn_per_call']:>10} {p2['insn_per_call'][k]['insn_per_call']:>10}")
    print(f"largest -fstack-usage frame (-Os): {os_['largest_frames'][0]}")
    print(t["summary"])
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
