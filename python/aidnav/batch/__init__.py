"""aidnav.batch: many missions or seeds at once, on Dask distributed.

cli.py is aidnav-batch (reprocess a set of missions with aidnav-smooth and
optionally aidnav-report, outputs under one tree with the manifest
batch.json); missions.py finds the missions (a directory tree or a list
file), merges their configuration overrides and keeps the manifest;
task.py is what a worker runs for one mission; dask_run.py is the shared
engine (a LocalCluster or an existing scheduler, items submitted and
collected with progress, failures and Ctrl-C) that aidnav-montecarlo uses
for its seeds and aidnav-identify may use for its evaluations.
docs/BATCH.md: running it on a cluster.

May import: the standard library, dask and distributed, aidnav.cli; runs
the tools (aidnav-smooth, aidnav-report) as programs found by
aidnav.cli.tool_path, never by importing them.
"""
