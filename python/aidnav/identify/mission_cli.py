"""aidnav-identify mission: maximum-likelihood error-model keys from missions.

    aidnav-identify mission LOG... [--params KEY,...] [--config F] [-o OUT.ini]
                    [--truth KEY=V,...] [--figure F.png] [--json F]
                    [--profile-points N] [--scheduler ADDR] [--workers N]

The likelihood is the binding's innovation log-likelihood (mission.py),
summed over the missions (used jointly), maximised over the logs of the
chosen keys (mle.fit), standard errors from the numerical Hessian, then the
profile likelihood of each key (mle.profile); a key whose profile does not
fall by 1.92 on both sides within a factor 10 of the estimate is "not
identifiable from these data" and keeps its configured value in the INI.

Where it runs: one mission and neither --scheduler, DASK_SCHEDULER_ADDRESS
nor --workers: in this process (every evaluation is one mission's run: a
cluster would only add its start-up and a round trip per evaluation).
Otherwise on Dask (aidnav.batch.dask_run): each likelihood evaluation maps
the missions over the workers (mission i preferably on worker i mod N, which
keeps its decoded samples: only the parameter values travel), and the
profile points -- independent inner optimisations -- are mapped over the
workers.  Every number is the same whatever the number of workers: each
mission's log-likelihood is computed by the same code from the same samples
and the sum is taken in the order of the LOG arguments.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time

from aidnav import cli
from aidnav.cli import CliError

PROG = "aidnav-identify"
Z2 = 2.0                                   # the table's interval: +- 2 standard errors


def add_parser(sub, epilog_fmt):
    from aidnav.batch import dask_run
    m = sub.add_parser("mission", help="maximum likelihood of error-model keys from missions",
                       description="Maximum-likelihood estimates of error-model INI keys from one "
                                   "or more missions (used jointly), with standard errors and "
                                   "profile likelihoods.",
                       epilog=MISSION_EPILOG, formatter_class=epilog_fmt)
    m.add_argument("logs", nargs="+", metavar="LOG", help="mission logs (LCM event logs), one per "
                   "mission; the vessel's fixes must be in the same log")
    m.add_argument("--params", metavar="KEY,...",
                   help="the INI keys to identify (default: " + ",".join(_default_params()) + ")")
    m.add_argument("--config", metavar="F", help="the INI to start from (default: the defaults)")
    m.add_argument("-o", "--output", metavar="OUT.ini",
                   help="write a complete INI (aidnav-smooth --print-config [--config F] with the "
                        "identified keys replaced), usable by aidnav-smooth and aidnav-navd")
    m.add_argument("--truth", metavar="KEY=V,...", action="append", default=[],
                   help="known true values (a simulation's), shown in the table")
    m.add_argument("--figure", metavar="F",
                   help="the profile likelihood of each parameter (F's name gets -KEY before "
                        "the suffix)")
    m.add_argument("--json", metavar="F", help="every number of the result as JSON")
    m.add_argument("--profile-points", type=int, default=7, metavar="N",
                   help="profile points per parameter, odd, over a factor 10 either side "
                        "(default 7); 0: no profiles, identifiability from the Hessian's "
                        "quadratic approximation of the profile (said in the summary)")
    m.add_argument("--quiet", action="store_true", help="no progress on stderr")
    dask_run.add_arguments(m)
    return m


def _default_params():
    from aidnav.identify import mission
    return mission.DEFAULT_PARAMS


MISSION_EPILOG = """\
default parameters: the colored fix and compass sigmas and time constants and
the compass white sigma.  The fixes the configured gate rejects at the
starting model are left out of every evaluation (counted in the summary) and
the gate is held open, so that every evaluation sums the same terms.

exit status: 0 done; 1 bad input (a log without the channels the filter
needs, a value the core refuses), one line naming the file or parameter;
2 bad usage (an unknown parameter: the valid ones are listed); 4 done, but a
parameter is not identifiable from these data (the INI keeps its configured
value).
"""


def _truth(texts, names):
    out = {}
    for t in texts:
        for kv in t.split(","):
            if not kv.strip():
                continue
            k, sep, v = kv.partition("=")
            k = k.strip()
            try:
                val = float(v)
            except ValueError:
                val = math.nan
            if not sep or not math.isfinite(val) or val <= 0:
                raise CliError(f"--truth {kv!r}: want KEY=VALUE with a positive number", 2)
            if k not in names:
                raise CliError(f"--truth {k}: not one of the parameters identified "
                               f"({', '.join(names)})", 2)
            out[k] = val
    return out


def _fig_name(base, key):
    stem, suf = os.path.splitext(base)
    return f"{stem}-{key}{suf}"


class DaskLoglik:
    """The joint log-likelihood with the missions mapped over Dask workers,
    summed in their order (the same sum as mission.SerialLoglik)."""

    def __init__(self, client, items):
        self.client, self.items = client, list(items)
        ws = sorted(client.scheduler_info(n_workers=-1)["workers"])
        self.where = [[ws[i % len(ws)]] if ws else None for i in range(len(self.items))]
        self.evaluations = 0
        self.gated = 0

    def parts(self, values):
        from aidnav.identify import mission
        futs = [self.client.submit(mission.mission_loglik, it, values, pure=False,
                                   workers=w, allow_other_workers=True)
                for it, w in zip(self.items, self.where)]
        return self.client.gather(futs)

    def __call__(self, values):
        self.evaluations += 1
        parts = self.parts(values)
        self.gated = max(self.gated, max(p[3] for p in parts))
        total = 0.0
        for p in parts:
            total += p[0]
        return total

    def info(self):
        from aidnav.identify import mission
        futs = [self.client.submit(mission.mission_info, it, pure=False, workers=w,
                                   allow_other_workers=True)
                for it, w in zip(self.items, self.where)]
        return self.client.gather(futs)

    def mapper(self, fn, args_list):
        futs = [self.client.submit(fn, *a, pure=False) for a in args_list]
        return self.client.gather(futs)


class _Talk:
    """Progress on stderr: a line per stage and every 25 evaluations."""

    def __init__(self, loglik, quiet):
        self.loglik, self.quiet, self.t0 = loglik, quiet, time.monotonic()
        self.n = 0

    def say(self, msg):
        if not self.quiet:
            print(f"{PROG}: {msg} ({time.monotonic() - self.t0:.0f} s)", file=sys.stderr, flush=True)

    def __call__(self, values):
        ll = self.loglik(values)
        self.n += 1
        if self.n % 25 == 0:
            self.say(f"{self.n} likelihood evaluations, last {ll:.10g}")
        return ll


def identify(items, names, *, loglik, profile_points=7, mapper=None, say=None, base=None,
             point_loglik=None):
    """The fit and the profiles; returns the MLResult with .method."""
    from aidnav.identify import mission, mle
    limits = {k: mission.key_range(k) for k in names}
    start = {k: float(base[k]) for k in names}
    res = mle.fit(loglik, start, limits=limits, progress=say)
    if profile_points:
        mle.profile(loglik, res, points=profile_points, limits=limits, progress=say, mapper=mapper,
                    point_loglik=point_loglik)
        res.method = f"profile likelihood, {profile_points} points over a factor 10 either side"
    else:
        # the quadratic approximation of the profile at a factor 10:
        # 0.5 (ln 10 / se)^2 must exceed chi2_1(0.95)/2 on both sides
        for k in names:
            se = res.se_log[k]
            res.identifiable[k] = bool(math.isfinite(se) and k not in res.at_bound
                                       and 0.5 * (math.log(10) / se) ** 2 > mle.DROP_95)
        res.method = "Hessian (quadratic approximation of the profile; --profile-points 0)"
    for k in res.at_bound:
        res.identifiable[k] = False
    return res


def table(res, names, default, truth, configured=False):
    """defaults (the --config's values when one is given: where the search
    started) / identified with +-2 SE / true side by side."""
    head = (f"  {'parameter':28s} {'configured' if configured else 'default':>10s} "
            f"{'identified':>12s}  {'+-2 SE interval':24s}")
    if truth:
        head += f" {'true':>10s}"
    lines = [head]
    for k in names:
        if res.identifiable.get(k):
            v, s = res.values[k], res.se_log[k]
            iv = f"[{v * math.exp(-Z2 * s):.4g}, {v * math.exp(Z2 * s):.4g}]"
            row = f"  {k:28s} {default[k]:10.4g} {v:12.4g}  {iv:24s}"
        else:
            why = "at its search bound" if k in res.at_bound else "from these data"
            row = f"  {k:28s} {default[k]:10.4g} {'not identifiable ' + why:>38s}"
        if truth:
            row += f" {truth[k]:10.4g}" if k in truth else f" {'-':>10s}"
        lines.append(row)
    return "\n".join(lines)


def figure(res, name, path, truth=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from aidnav.identify import mle
    vals, prof = res.profiles[name]
    fig, ax = plt.subplots(figsize=(6, 4))
    top = max(res.loglik, float(np.max(prof)))
    ax.semilogx(vals, prof - top, "o-", label="profile log-likelihood")
    ax.axhline(-mle.DROP_95, color="grey", ls="--", label="-1.92 (95 %)")
    ax.axvline(res.values[name], color="C1", label="estimate")
    if truth and name in truth:
        ax.axvline(truth[name], color="C2", ls=":", label="true")
    ax.set_xlabel(name)
    ax.set_ylabel("log-likelihood - maximum")
    ax.set_title(f"{name}: " + ("identifiable" if res.identifiable[name] else
                                 "not identifiable from these data"))
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, format=os.path.splitext(str(path))[1][1:] or "png")
    plt.close(fig)


def main(args):
    from aidnav.identify import mission
    from aidnav.identify.cli import replace_keys, smooth_config
    names = ([x.strip() for x in args.params.split(",") if x.strip()] if args.params
             else list(mission.DEFAULT_PARAMS))
    if not names:
        raise CliError("--params: no parameter given", 2)
    mission.check_params(names)
    truth = _truth(args.truth, names)
    if args.profile_points and (args.profile_points < 3 or args.profile_points % 2 == 0):
        raise CliError("--profile-points N: 0, or an odd number >= 3", 2)
    if args.figure and not args.profile_points:
        raise CliError("--figure needs the profiles (--profile-points N, not 0)", 2)
    for p in args.logs:
        if not os.path.isfile(p):
            raise CliError(f"{p}: no such file")
    if len(set(map(os.path.realpath, args.logs))) != len(args.logs):
        raise CliError("a LOG given twice (it would count twice in the joint likelihood)", 2)
    figs = [_fig_name(args.figure, k) for k in names] if args.figure else []
    cli.refuse_overwrite(list(args.logs) + [args.config], [args.output, args.json] + figs)
    pending = {}
    if args.output:
        pending["ini"] = cli.AtomicOutput(args.output)
    if args.json:
        pending["json"] = cli.AtomicOutput(args.json)
    figout = {k: cli.AtomicOutput(f) for k, f in zip(names, figs)}
    base_text = smooth_config(args.config)
    base = mission.flat_ini(base_text)
    default = {k: float(base[k]) for k in names}
    items = [(os.path.abspath(p), base) for p in args.logs]
    from aidnav.batch import dask_run
    use_dask = len(items) > 1 or bool(args.workers) or bool(dask_run.scheduler_address(args.scheduler))
    t0 = time.monotonic()
    if use_dask:
        try:
            with dask_run.open_client(args, prog=PROG, quiet=args.quiet) as client:
                ll = DaskLoglik(client, items)
                talk = _Talk(ll, args.quiet)
                talk.say(f"decoding {len(items)} missions on the workers")
                info = ll.info()
                res = identify(items, names, loglik=talk, profile_points=args.profile_points,
                               mapper=ll.mapper, say=talk.say, base=base,
                               point_loglik=mission.SerialLoglik(items))
                where = f"Dask, {len(client.scheduler_info(n_workers=-1)['workers'])} workers"
        except dask_run.ClusterError as e:
            raise CliError(str(e)) from None
    else:
        ll = mission.SerialLoglik(items)
        talk = _Talk(ll, args.quiet)
        talk.say(f"decoding {items[0][0]}")
        info = [mission.mission_info(it) for it in items]
        res = identify(items, names, loglik=talk, profile_points=args.profile_points,
                       say=talk.say, base=base)
        where = "in this process (one mission)"
    wall = time.monotonic() - t0
    print(f"{PROG} mission: {len(items)} mission{'s' if len(items) > 1 else ''} used jointly")
    for m in info:
        print(f"  {m['log']}: {m['samples']['heading']} headings, {m['fixes_used']} fixes"
              + (f" ({m['fixes_removed']} rejected by the gate at the starting model, left out)"
                 if m['fixes_removed'] else "")
              + "".join(f"; {v[0]} {k} samples refused by the core and skipped (first {k}[{v[1]}]: {v[2]})"
                        for k, v in m.get("refused", {}).items()))
    print(f"  maximum log-likelihood {res.loglik:.10g} after {res.evaluations} evaluations "
          f"(fit and Hessian), {wall:.0f} s, {where}")
    print(f"  identifiability: {res.method}")
    if ll.gated:
        print(f"  WARNING: an evaluation gated {ll.gated} fixes with the gate held open: "
              "the likelihood summed different terms")
    print(table(res, names, default, truth, configured=bool(args.config)))
    ident = [(mission.section_of(k), k, f"{res.values[k]:.6g}",
              f"aidnav-identify mission: +-2 SE [{res.values[k] * math.exp(-Z2 * res.se_log[k]):.4g}, "
              f"{res.values[k] * math.exp(Z2 * res.se_log[k]):.4g}] (default {default[k]:g})")
             for k in names if res.identifiable[k]]
    if args.output:
        kept = [k for k in names if not res.identifiable[k]]
        with open(pending["ini"].tmp, "w") as f:
            f.write(f"; aidnav-identify mission {' '.join(args.logs)} --params {','.join(names)}\n")
            if kept:
                f.write(f"; not identifiable from these data, configured value kept: {', '.join(kept)}\n")
            f.write(replace_keys(base_text, ident) if ident else base_text)
    if args.json:
        with open(pending["json"].tmp, "w") as f:
            json.dump(dict(logs=list(args.logs), missions=info, params=names, default=default,
                           truth=truth, values=res.values, se_log=res.se_log,
                           identifiable=res.identifiable, at_bound=res.at_bound,
                           loglik=res.loglik, evaluations=res.evaluations, method=res.method,
                           gated_in_evaluations=ll.gated, wall_s=wall, where=where,
                           profiles={k: dict(values=list(map(float, v)), loglik=list(map(float, p)))
                                     for k, (v, p) in res.profiles.items()}),
                      f, indent=1, default=float)
            f.write("\n")
    for k, o in figout.items():
        figure(res, k, o.tmp, truth)
    for o in list(pending.values()) + list(figout.values()):
        o.commit()
    return 0 if all(res.identifiable[k] for k in names) else 4
