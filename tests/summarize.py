#!/usr/bin/env python3
"""Sum the counts every test suite left in build/test-results/ and print the
one summary line of `make test`: "N passed, N failed".

A suite leaves either <name>.txt with a line "passed N failed M" or a JUnit
XML file (pytest --junitxml).  A suite that exited non-zero without leaving
any failure in its counts is counted as one failure (it crashed)."""
import pathlib
import re
import sys
import xml.etree.ElementTree as ET


def main(results_dir: str) -> int:
    d = pathlib.Path(results_dir)
    passed = failed = 0
    rows = []
    for f in sorted(d.glob("*.txt")):
        m = re.search(r"passed\s+(\d+)\s+failed\s+(\d+)", f.read_text())
        if not m:
            rows.append((f.stem, 0, 1, "no counts"))
            failed += 1
            continue
        p, q = int(m.group(1)), int(m.group(2))
        rows.append((f.stem, p, q, ""))
        passed += p
        failed += q
    for f in sorted(d.glob("*.xml")):
        root = ET.parse(f).getroot()
        suites = [root] if root.tag == "testsuite" else list(root.iter("testsuite"))
        tests = sum(int(s.get("tests", 0)) for s in suites)
        bad = sum(int(s.get("failures", 0)) + int(s.get("errors", 0)) for s in suites)
        skipped = sum(int(s.get("skipped", 0)) for s in suites)
        rows.append((f.stem, tests - bad - skipped, bad, f"{skipped} skipped" if skipped else ""))
        passed += tests - bad - skipped
        failed += bad
    crashed = d / "_crashed.log"
    if crashed.exists():
        for line in crashed.read_text().splitlines():
            name = line.split()[1].rstrip(":")
            # A suite that failed tests also exits non-zero: count a crash only
            # when its counts show no failure.
            if not any(r[0] == name and r[2] > 0 for r in rows):
                rows.append((name, 0, 1, "exited non-zero"))
                failed += 1
    print("\nsuite                               passed  failed")
    for name, p, q, note in rows:
        print(f"{name:<34} {p:>7} {q:>7}  {note}")
    print(f"{passed} passed, {failed} failed")
    return 1 if failed or passed == 0 else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "build/test-results"))
