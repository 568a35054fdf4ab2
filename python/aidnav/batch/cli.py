#!/usr/bin/env python3
"""aidnav-batch: reprocess a set of missions with aidnav-smooth on Dask distributed.

    aidnav-batch INPUT... --out DIR [--config F] [--report] [--force]
                 [--scheduler tcp://HOST:8786] [--workers N] [--no-dashboard]

Each mission (a folder of vehicle/vessel logs in a tree, or a line of a list
file: aidnav.batch.missions) is one task on a Dask worker (aidnav.batch.task):
aidnav-smooth, and aidnav-report with --report, into DIR/NAME/ (nav.lcmlog,
summary.json, config.ini when a configuration was given, report/), every
file renamed into place whole.  DIR/batch.json, the manifest, has for every
mission its inputs (path, size, SHA-256), its configuration's SHA-256, the
tools' versions, its status and reason, figures of merit from the
smoother's summary, its outputs (size, SHA-256) and wall time; it is
rewritten (temporary + rename) as each mission finishes, so it is whole at
any moment and lists only what is in place.  A second run skips every
mission whose entry is current (same inputs, configuration and tools,
outputs in place) and runs the rest; --force runs them all.
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import datetime
import fcntl
import os
import shutil
import sys
import time

from aidnav import cli
from aidnav.batch import dask_run, missions as ms, task

PROG = "aidnav-batch"

EPILOG = """\
missions: a directory INPUT is a tree; every folder in it that holds *.lcmlog
files is a mission named by its path in the tree (its outputs go to the same
path under DIR); a file mission.ini in it overrides --config's keys for it.
A list file INPUT has one mission a line:
    NAME LOG [LOG ...] [SECTION.KEY=VALUE ...]
(log paths relative to the list file; # comments; e.g.
    2026/m014 m014/vehicle.lcmlog m014/vessel.lcmlog navigator.lever_dvl_m=0.4,0,1.1)

exit status: 0 every mission done; 3 every mission done, some with faults
the smoother reported (data dropped, gaps crossed, recoveries: see
batch.json); 1 a mission failed or its result is not to be trusted (each
named on stderr with its reason; the others are done), or bad input;
2 bad usage; 130 interrupted (Ctrl-C: batch.json lists what finished).
Running it on a cluster: docs/BATCH.md.
"""


class Parser(argparse.ArgumentParser):
    def error(self, message):
        raise cli.CliError(f"{message}\n({PROG} --help for usage)", cli.EXIT_USAGE)


def build_parser():
    p = Parser(prog=PROG, formatter_class=argparse.RawDescriptionHelpFormatter,
               description="Reprocess missions with aidnav-smooth (and aidnav-report) as Dask tasks; "
               "outputs under DIR mirroring the input, manifest DIR/batch.json.", epilog=EPILOG)
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="a directory tree of missions, or a list file")
    p.add_argument("--out", required=True, metavar="DIR", help="output tree (created)")
    p.add_argument("--config", metavar="F", help="aidnav-smooth INI file for every mission (overrides on top)")
    p.add_argument("--report", action="store_true", help="also aidnav-report each mission into NAME/report/")
    p.add_argument("--force", action="store_true", help="run every mission, current or not")
    p.add_argument("--quiet", action="store_true", help="no progress (failures are still reported)")
    dask_run.add_arguments(p)
    return p


def _utc():
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def _remove_stale(out_root, old, new_outputs):
    """Outputs the previous entry listed that this run did not write."""
    keep = {o["path"] for o in new_outputs}
    for o in (old or {}).get("outputs", []):
        if o["path"] not in keep:
            try:
                os.unlink(os.path.join(out_root, o["path"]))
            except OSError:
                pass


def main(argv=None):
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    t_start = time.monotonic()
    out_root = os.path.abspath(args.out)
    found = ms.discover(args.inputs, exclude=out_root)
    base_text = ""
    if args.config:
        try:
            with open(args.config, encoding="utf-8") as f:
                base_text = f.read()
        except (OSError, UnicodeError) as e:
            raise cli.CliError(f"{args.config}: cannot read: {getattr(e, 'strerror', None) or e}") from None
    for m in found:
        for lg in m.logs:
            if os.path.commonpath([os.path.abspath(lg), out_root]) == out_root:
                raise cli.CliError(f"{lg}: an input inside --out {args.out}; give another output folder",
                                   cli.EXIT_USAGE)
    try:
        os.makedirs(out_root, exist_ok=True)
        lock = os.open(os.path.join(out_root, ".batch.lock"), os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as e:
        raise cli.CliError(f"{args.out}: cannot create: {e.strerror}") from None
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        raise cli.CliError(f"{args.out}: another aidnav-batch is writing there") from None
    manifest_path = os.path.join(out_root, ms.MANIFEST)
    entries = ms.load_manifest(manifest_path)
    staging = os.path.join(out_root, task.STAGING)
    shutil.rmtree(staging, ignore_errors=True)      # a killed run's leftovers (we hold the lock)

    # inputs hashed here, in threads (the driver sees the same files as the workers)
    plans, bad = {}, {}

    def plan(m):
        text = ms.merge_config(base_text, m.overrides)
        conf_hash = ms.sha256_text(text + ("\n[aidnav-batch]\nreport = 1\n" if args.report else ""))
        return m, ms.input_entries(m.logs), text, conf_hash

    with cf.ThreadPoolExecutor(max_workers=4) as ex:
        futs = {ex.submit(plan, m): m for m in found}
        for f in cf.as_completed(futs):
            m = futs[f]
            try:
                plans[m.name] = f.result()
            except OSError as e:
                bad[m.name] = f"{e.filename or m.source}: cannot read: {e.strerror}"

    try:
        return _run_batch(args, found, plans, bad, entries, manifest_path, staging, out_root, t_start)
    except dask_run.ClusterError as e:
        raise cli.CliError(str(e)) from None
    finally:
        os.close(lock)


def say(line):
    """A line on stderr that does not run into the progress bar on a terminal."""
    sys.stderr.write(("\r\033[K" if sys.stderr.isatty() else "") + line + "\n")
    sys.stderr.flush()


def _run_batch(args, found, plans, bad, entries, manifest_path, staging, out_root, t_start):
    code = cli.EXIT_OK
    failed, faults, done_now, skipped, todo = [], [], 0, 0, []
    interrupted = False
    with dask_run.open_client(args, prog=PROG, quiet=args.quiet) as client:
        try:
            tool = client.submit(task.tool_identity, args.report, pure=False).result()
        except RuntimeError as e:
            raise cli.CliError(str(e)) from None
        extra = lambda: {"updated_utc": _utc(), "tool": tool}      # noqa: E731
        for name, reason in sorted(bad.items()):
            _remove_stale(out_root, entries.get(name), [])
            entries[name] = {"status": "failed", "reason": reason, "inputs": None, "outputs": [],
                             "finished_utc": _utc()}
            failed.append(name)
            say(f"{PROG}: {name}: {reason}")
        for m in found:
            if m.name not in plans:
                continue
            _, inputs, text, conf_hash = plans[m.name]
            if not args.force and ms.is_current(entries.get(m.name), inputs, conf_hash, tool, out_root):
                skipped += 1
                st = entries[m.name]["status"]
                if st == "faults":
                    faults.append(m.name)
                continue
            out_dir = out_root if m.name == "." else os.path.join(out_root, m.name)
            todo.append(({"name": m.name, "logs": m.logs, "out_dir": out_dir, "staging_root": staging,
                          "config_text": text or None, "report": args.report, "title": m.name},
                         inputs, conf_hash))
        if bad:
            ms.write_manifest(manifest_path, entries, extra())
        if not args.quiet:
            print(f"{PROG}: {len(found)} missions: {len(todo)} to run, {skipped} current (skipped)"
                  + (f", {len(bad)} unreadable" if bad else ""), file=sys.stderr)
        try:
            for d in dask_run.run_items(client, task.process_mission, [t[0] for t in todo], prog=PROG,
                                        names=[t[0]["name"] for t in todo], progress=not args.quiet,
                                        key_prefix="mission", on_failure=lambda d: None):
                spec, inputs, conf_hash = todo[d.index]
                name = spec["name"]
                old = entries.get(name)
                if d.ok:
                    r = d.value
                else:
                    r = {"status": "failed", "reason": f"task failed: {d.error}", "outputs": [],
                         "figures": {}, "exit_status": None, "tool": tool}
                _remove_stale(out_root, old, r.get("outputs", []))
                entries[name] = {"inputs": inputs, "config_sha256": conf_hash, **r, "finished_utc": _utc()}
                ms.write_manifest(manifest_path, entries, extra())
                done_now += 1
                if r["status"] in ("failed", "untrusted"):
                    failed.append(name)
                    say(f"{PROG}: {name}: {r['status']}: {r['reason']}")
                elif r["status"] == "faults":
                    faults.append(name)
                    if not args.quiet:
                        say(f"{PROG}: {name}: written with faults: {r['reason']}")
        except KeyboardInterrupt:
            interrupted = True
    shutil.rmtree(staging, ignore_errors=True)
    wall = time.monotonic() - t_start
    if interrupted:
        print(f"{PROG}: interrupted: {done_now} of {len(todo)} missions finished this run "
              f"({manifest_path} lists them; run again to do the rest)", file=sys.stderr)
        return 130
    if failed:
        code = cli.EXIT_BAD_INPUT
    elif faults:
        code = 3
    print(f"{PROG}: {len(found)} missions: {done_now} run, {skipped} skipped (current), "
          f"{len(failed)} failed, {len(faults)} with faults; {wall:.1f} s; manifest {manifest_path}",
          file=sys.stderr)
    return code


def run():
    """Console-script entry point (pyproject.toml [project.scripts])."""
    sys.exit(cli.run_cli(PROG, main))


if __name__ == "__main__":
    run()
