"""Missions of aidnav-batch: where they are, their configuration, the manifest.

A mission is a group of LCM logs (vehicle and vessel) smoothed together,
with a name that is also its output folder under --out:

  - a directory INPUT: every folder of its tree that holds *.lcmlog files
    directly is a mission (its logs in name order); its name is the folder's
    path relative to INPUT ("." when INPUT itself holds the logs).  With
    several INPUTs each name starts with the INPUT's own folder name.  A
    file mission.ini in the folder (keys of aidnav-smooth's INI) overrides
    --config for that mission.
  - a list file INPUT: one mission a line, `NAME LOG [LOG ...]
    [SECTION.KEY=VALUE ...]` (shell-style quoting; # starts a comment; log
    paths relative to the list file's folder); the overrides are the
    mission's configuration keys.

The configuration of a mission is --config's text with the overridden keys'
lines replaced and the keys it lacks appended (aidnav-smooth refuses a key
given twice, so an override never repeats a key); its SHA-256 is the
manifest's config hash.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import shlex

from aidnav.cli import CliError, EXIT_USAGE

MISSION_INI = "mission.ini"
LOG_SUFFIX = ".lcmlog"
MANIFEST = "batch.json"
MANIFEST_FORMAT = "aidnav-batch/1"
OVERRIDE_RE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\.([A-Za-z_][A-Za-z0-9_]*)=(.*)$")
NAME_RE = re.compile(r"^[A-Za-z0-9_.+-]+(/[A-Za-z0-9_.+-]+)*$")


@dataclasses.dataclass
class Mission:
    name: str                     # output folder under --out ("." = --out itself)
    logs: list                    # absolute paths
    overrides: list               # [(section, key, value, where)]
    source: str                   # where it was found (folder or list file:line)


def _check_name(name, where):
    if name != "." and (not NAME_RE.match(name) or any(p in (".", "..") for p in name.split("/"))):
        raise CliError(f"{where}: mission name {name!r}: letters, digits, _.+- and / between "
                       "parts only (no '..', no absolute path)", EXIT_USAGE)


def _read_lines(path):
    try:
        with open(path, encoding="utf-8") as f:
            return f.read().splitlines()
    except (OSError, UnicodeError) as e:
        raise CliError(f"{path}: cannot read: {getattr(e, 'strerror', None) or e}") from None


def read_overrides(path):
    """(section, key, value, where) of an INI fragment (mission.ini)."""
    out, section = [], None
    lines = _read_lines(path)
    for n, raw in enumerate(lines, 1):
        line = raw.strip()
        if not line or line[0] in ";#":
            continue
        m = re.match(r"^\[([A-Za-z_][A-Za-z0-9_]*)\]$", line)
        if m:
            section = m.group(1)
            continue
        k, sep, v = line.partition("=")
        if not sep or section is None or not re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", k.strip()):
            raise CliError(f"{path}:{n}: not a 'key = value' line in a [section]: {raw.strip()[:80]!r}")
        out.append((section, k.strip(), v.strip(), f"{path}:{n}"))
    return out


def _missions_of_tree(root, prefix, exclude=None):
    found = []
    for d, dirs, files in os.walk(root, followlinks=False):
        # the output tree inside an input tree: its nav.lcmlog files are no missions
        dirs[:] = sorted(x for x in dirs if not exclude or os.path.abspath(os.path.join(d, x)) != exclude)
        logs = sorted(f for f in files if f.endswith(LOG_SUFFIX))
        if not logs:
            continue
        rel = os.path.relpath(d, root)
        name = rel if not prefix else (prefix if rel == "." else f"{prefix}/{rel}")
        name = name.replace(os.sep, "/")
        _check_name(name, d)
        ini = os.path.join(d, MISSION_INI)
        ov = read_overrides(ini) if os.path.isfile(ini) else []
        found.append(Mission(name, [os.path.abspath(os.path.join(d, f)) for f in logs], ov, d))
    return found


def _missions_of_list(path):
    base = os.path.dirname(os.path.abspath(path))
    found = []
    lines = _read_lines(path)
    for n, raw in enumerate(lines, 1):
        where = f"{path}:{n}"
        try:
            toks = shlex.split(raw, comments=True)
        except ValueError as e:
            raise CliError(f"{where}: {e}", EXIT_USAGE) from None
        if not toks:
            continue
        name, logs, ov = toks[0], [], []
        _check_name(name, where)
        for t in toks[1:]:
            m = OVERRIDE_RE.match(t)
            if m:
                ov.append((m.group(1), m.group(2), m.group(3), where))
            else:
                logs.append(os.path.abspath(os.path.join(base, t)))
        if not logs:
            raise CliError(f"{where}: mission {name}: no log (NAME LOG [LOG ...] [SECTION.KEY=VALUE ...])",
                           EXIT_USAGE)
        found.append(Mission(name, logs, ov, where))
    if not found:
        raise CliError(f"{path}: no mission in the list file")
    return found


def discover(inputs, exclude=None):
    """Every mission of the INPUTs (directories or list files), names unique;
    exclude: a folder (absolute) not to look into (the output tree)."""
    missions = []
    several = len(inputs) > 1
    for inp in inputs:
        if os.path.isdir(inp):
            prefix = os.path.basename(os.path.normpath(os.path.abspath(inp))) if several else ""
            ms = _missions_of_tree(inp, prefix, exclude)
            if not ms:
                raise CliError(f"{inp}: no folder with *{LOG_SUFFIX} files in the tree")
            missions += ms
        elif os.path.isfile(inp):
            if inp.endswith(LOG_SUFFIX):
                raise CliError(f"{inp}: a log, not a mission: give its folder, or a list file "
                               "(NAME LOG [LOG ...] a line)", EXIT_USAGE)
            missions += _missions_of_list(inp)
        else:
            raise CliError(f"{inp}: no such file or directory")
    seen = {}
    for m in missions:
        if m.name in seen:
            raise CliError(f"mission {m.name} twice: {seen[m.name]} and {m.source}", EXIT_USAGE)
        seen[m.name] = m.source
    for m in missions:          # a mission folder named like another's report folder would mix files
        parent, _, last = m.name.rpartition("/")
        if last == "report" and (parent or ".") in seen:
            raise CliError(f"mission {m.name} ({m.source}): its folder would be the report folder of "
                           f"mission {parent or '.'}", EXIT_USAGE)
    return missions


def merge_config(base_text, overrides):
    """--config's text with the overrides applied (see the module docstring)."""
    want = {}
    for sec, key, val, where in overrides:
        want[(sec, key)] = val          # a later override (list line, then mission.ini order) wins
    lines = base_text.splitlines() if base_text else []
    done, section, out = set(), None, []
    for raw in lines:
        s = raw.strip()
        m = re.match(r"^\[([^\]]+)\]", s)
        if m:
            section = m.group(1).strip()
        elif s and s[0] not in ";#" and "=" in s:
            k = s.split("=", 1)[0].strip()
            if (section, k) in want:
                out.append(f"{k} = {want[(section, k)]}")
                done.add((section, k))
                continue
        out.append(raw)
    rest = {}
    for (sec, key), val in want.items():
        if (sec, key) not in done:
            rest.setdefault(sec, []).append((key, val))
    for sec, kvs in rest.items():
        out.append(f"[{sec}]")
        out += [f"{k} = {v}" for k, v in kvs]
    text = "\n".join(out)
    return text + "\n" if text else ""


def sha256_file(path, bufsize=1 << 20):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while True:
            b = f.read(bufsize)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


def sha256_text(text):
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def input_entries(logs):
    """[{path, size, sha256}] of a mission's logs (OSError for one that cannot be read)."""
    out = []
    for p in logs:
        st = os.stat(p)
        out.append({"path": p, "size": st.st_size, "sha256": sha256_file(p)})
    return out


def load_manifest(path):
    """The manifest's missions ({} when there is none); CliError when it is damaged."""
    if not os.path.exists(path):
        return {}
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except (OSError, ValueError, UnicodeError) as e:
        raise CliError(f"{path}: damaged manifest ({e}); move it away to start anew") from None
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT or \
            not isinstance(data.get("missions"), dict):
        raise CliError(f"{path}: not an aidnav-batch manifest (format {MANIFEST_FORMAT})")
    return data["missions"]


def write_manifest(path, missions, extra):
    """batch.json written to a temporary beside it and renamed over it."""
    data = {"format": MANIFEST_FORMAT, **extra,
            "missions": {k: missions[k] for k in sorted(missions)}}
    tmp = f"{path}.partial-{os.getpid()}"
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(data, f, indent=2)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


CURRENT_STATUSES = ("ok", "faults")


def is_current(entry, inputs, config_sha256, tool, out_root):
    """True when a manifest entry stands for these inputs, this configuration
    and these tools, finished, and its outputs are still in place at their size."""
    if not entry or entry.get("status") not in CURRENT_STATUSES:
        return False
    if entry.get("inputs") != inputs or entry.get("config_sha256") != config_sha256 or entry.get("tool") != tool:
        return False
    for o in entry.get("outputs", []):
        try:
            if os.path.getsize(os.path.join(out_root, o["path"])) != o["size"]:
                return False
        except OSError:
            return False
    return True
