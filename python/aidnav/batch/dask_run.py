"""Run independent work items on Dask distributed: the one engine behind
aidnav-batch (missions), aidnav-montecarlo (seeds) and, for its author,
aidnav-identify mission (likelihood evaluations).

The API, for a tool that has N independent items:

    from aidnav.batch import dask_run

    p = argparse.ArgumentParser(...)
    dask_run.add_arguments(p)                 # --scheduler, --workers, --dashboard / --no-dashboard
    args = p.parse_args()
    with dask_run.open_client(args, prog="aidnav-X") as client:       # or open_client(scheduler=..., workers=...)
        for done in dask_run.run_items(client, fn, items, prog="aidnav-X",
                                       names=[...], progress=True):
            done.index, done.item, done.ok, done.value, done.error   # in completion order

An optimiser that evaluates the same items again and again (aidnav-identify
mission: one likelihood per mission and parameter vector) opens the client
once and calls map_ordered(client, fn, items, progress=False) per
evaluation, fn a functools.partial of a module-level function with the
parameters bound (the workers and their imports stay up between calls).

`fn(item)` runs on a worker: a module-level function (pickled by
reference, so its module must be importable there: the aidnav package on
every worker) whose arguments and result are small (paths, numbers, arrays
of one item).  It must be deterministic in its item alone (no state shared
between items) so that the results do not depend on the number of workers
or on which worker ran what; collect them by index, not by arrival order.
An exception in fn is that item's failure (done.ok False, done.error the
exception text, one line), never the others': run_items goes on with the
rest.  A worker process that dies (killed, out of memory) has its items
rescheduled on the others by the scheduler (distributed's allowed-failures,
3 by default); an item whose workers died that often fails with
KilledWorker.  Ctrl-C (KeyboardInterrupt) in the loop cancels every item not
yet finished and re-raises: the caller keeps what it had collected.

open_client:
  - scheduler=None and no DASK_SCHEDULER_ADDRESS: an in-process
    LocalCluster, `workers` worker processes (default: one per core) of one
    thread each, every server on 127.0.0.1 (scheduler, workers, the
    dashboard), closed (workers ended) on leaving the with-block;
  - scheduler="tcp://HOST:8786" (or the environment's
    DASK_SCHEDULER_ADDRESS, Dask's own convention): that cluster; with
    workers=N it waits (up to `wait_s`) for N workers;
  - the dashboard's address is printed on stderr when one is up
    (dashboard=False or --no-dashboard: none is started for a LocalCluster).

Progress: one bar on stderr ("[#####.....] 12/40 done, 1 failed, 35 s"),
redrawn in place on a terminal, a line per quarter otherwise.

May import: the standard library, dask, distributed.  Nothing here knows
about navigation.
"""
from __future__ import annotations

import contextlib
import dataclasses
import os
import sys
import time
import warnings

from aidnav.cli import positive_int

LOOPBACK = "127.0.0.1"
DEFAULT_DASHBOARD = LOOPBACK + ":8787"


def add_arguments(parser, workers_help=None):
    """--scheduler ADDRESS, --workers N, --dashboard ADDR / --no-dashboard."""
    g = parser.add_argument_group("Dask distributed (docs/BATCH.md)")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask scheduler (tcp://HOST:8786); default: $DASK_SCHEDULER_ADDRESS, "
                   "else an in-process LocalCluster on 127.0.0.1")
    g.add_argument("--workers", type=positive_int, metavar="N",
                   help=workers_help or "LocalCluster: N worker processes (default: one per core); "
                   "--scheduler: wait until the cluster has N workers")
    g.add_argument("--dashboard", metavar="HOST:PORT", default=DEFAULT_DASHBOARD,
                   help=f"LocalCluster's dashboard address (default {DEFAULT_DASHBOARD}; "
                   "another free port if it is taken)")
    g.add_argument("--no-dashboard", dest="dashboard", action="store_const", const=None,
                   help="no dashboard for the LocalCluster")
    return g


class ClusterError(Exception):
    """The cluster could not be started or reached (one line)."""


def scheduler_address(scheduler=None):
    """The scheduler to use: the argument, else DASK_SCHEDULER_ADDRESS (or
    dask's scheduler-address setting), else None (a LocalCluster)."""
    if scheduler:
        return scheduler
    env = os.environ.get("DASK_SCHEDULER_ADDRESS")
    if env:
        return env
    import dask
    return dask.config.get("scheduler-address", None) or None


@contextlib.contextmanager
def open_client(args=None, *, scheduler=None, workers=None, dashboard=DEFAULT_DASHBOARD,
                prog="aidnav", quiet=False, wait_s=60.0):
    """A distributed.Client for the with-block (see the module docstring).
    `args`: a Namespace from add_arguments (its scheduler, workers and
    dashboard win over the keywords)."""
    if args is not None:
        scheduler = getattr(args, "scheduler", scheduler)
        workers = getattr(args, "workers", workers)
        dashboard = getattr(args, "dashboard", dashboard)
    import logging
    from distributed import Client, LocalCluster
    address = scheduler_address(scheduler)
    cluster = None
    try:
        if address:
            import dask
            connect = dask.config.get("distributed.comm.timeouts.connect", "30s")
            try:
                client = Client(address, timeout=connect)
            except (OSError, TimeoutError) as e:
                raise ClusterError(f"{address}: cannot reach the scheduler: {e}") from None
            if workers:
                try:
                    client.wait_for_workers(workers, timeout=wait_s)
                except TimeoutError:
                    n = len(client.scheduler_info(n_workers=-1)["workers"])
                    client.close()
                    raise ClusterError(f"{address}: {n} workers after {wait_s:.0f} s, "
                                       f"{workers} asked for (--workers)") from None
        else:
            n = workers or os.cpu_count() or 1
            try:
                with warnings.catch_warnings():
                    # "Port 8787 is already in use ... on port N instead": the link printed says where
                    warnings.filterwarnings("ignore", message=r"Port \d+ is already in use")
                    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                           host=LOOPBACK, dashboard_address=dashboard,
                                           silence_logs=logging.CRITICAL)
            except OSError as e:
                raise ClusterError(f"cannot start a LocalCluster of {n} workers: {e}") from None
            client = Client(cluster)
        if not quiet:
            what = (f"scheduler {address}" if address else
                    f"LocalCluster of {len(client.scheduler_info()['workers'])} workers on {LOOPBACK}")
            print(f"{prog}: {what}", file=sys.stderr)
            link = dashboard_link(client)
            if link:
                print(f"{prog}: dashboard {link}", file=sys.stderr)
        try:
            yield client
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()


def _scheduler_has_dashboard(dask_scheduler=None):
    # the scheduler's HTTP server is up in any case (health, metrics); the
    # dashboard's pages only when distributed connected bokeh's to it
    return "distributed.dashboard.scheduler" in sys.modules and \
        "dashboard" in getattr(dask_scheduler, "services", {})


def dashboard_link(client):
    """The dashboard's address when one is up, else None."""
    try:
        if not client.run_on_scheduler(_scheduler_has_dashboard):
            return None
        return client.dashboard_link
    except Exception:       # noqa: BLE001 (an old or odd scheduler: no link, not an error)
        return None


@dataclasses.dataclass
class Done:
    """One finished item: ok with its value, or its error (one line)."""
    index: int
    item: object
    ok: bool
    value: object = None
    error: str = ""


class Progress:
    """A bar over the items on stderr."""

    def __init__(self, prog, total, enabled=True, stream=None):
        self.prog, self.total, self.enabled = prog, total, enabled and total > 0
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.t0 = time.monotonic()
        self.done = self.failed = 0
        self._last_q = -1

    def update(self, ok):
        self.done += 1
        self.failed += 0 if ok else 1
        if not self.enabled:
            return
        q = 4 * self.done // self.total
        if not self.tty and q == self._last_q and self.done != self.total:
            return
        self._last_q = q
        width = 30
        fill = width * self.done // self.total
        line = (f"{self.prog}: [{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} done"
                + (f", {self.failed} failed" if self.failed else "")
                + f", {time.monotonic() - self.t0:.0f} s")
        self.stream.write(("\r" + line + "  ") if self.tty else line + "\n")
        if self.tty and self.done == self.total:
            self.stream.write("\n")
        self.stream.flush()

    def message(self, text):
        """A line of its own (a failed item's reason) that does not break the bar."""
        self.stream.write(("\r" if self.tty else "") + text + ("\n"))
        self.stream.flush()


def _one_line(e):
    s = f"{type(e).__name__}: {e}" if not str(e) else str(e)
    return " ".join(s.split()) or type(e).__name__


def run_items(client, fn, items, *, prog="aidnav", names=None, progress=True, key_prefix=None,
              on_failure=None):
    """Submit fn(item) for every item; yield a Done per item as they finish.
    names[i]: the item's name in a failure message (default its index);
    on_failure(done): called for a failed item before it is yielded (default:
    a line "{prog}: {name}: {error}" on stderr).  Ctrl-C cancels the rest and
    re-raises KeyboardInterrupt."""
    from distributed import as_completed
    items = list(items)
    names = list(names) if names is not None else [str(i) for i in range(len(items))]
    prefix = key_prefix or getattr(fn, "__name__", "item")
    bar = Progress(prog, len(items), enabled=progress)
    # key: the item's name and a token of this call, so two runs of one item
    # in one session (a retry by the caller) are not mistaken for one
    token = f"{os.getpid()}-{time.monotonic_ns()}"
    futures = [client.submit(fn, it, key=f"{prefix}-{names[i]}-{token}", pure=False)
               for i, it in enumerate(items)]
    index = {f.key: i for i, f in enumerate(futures)}
    pending = set(futures)
    try:
        for fut in as_completed(futures):
            i = index[fut.key]
            pending.discard(fut)
            try:
                value = fut.result()
                done = Done(i, items[i], True, value)
            except Exception as e:    # noqa: BLE001 (the item's failure, reported, not raised)
                done = Done(i, items[i], False, error=_one_line(e))
            fut.release()
            bar.update(done.ok)
            if not done.ok:
                if on_failure:
                    on_failure(done)
                else:
                    bar.message(f"{prog}: {names[i]}: {done.error}")
            yield done
    except (KeyboardInterrupt, GeneratorExit):
        if pending:
            client.cancel(list(pending), force=True)
        raise


def map_ordered(client, fn, items, **kw):
    """Every item's Done in item order (after all have finished)."""
    out = [None] * len(items)
    for d in run_items(client, fn, items, **kw):
        out[d.index] = d
    return out
