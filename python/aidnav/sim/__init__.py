"""aidnav.sim: the mission simulator (aidnav-sim: cli.py) and the raw-dump writer
(dumps.py: the simulated sensors as a CAN dump and serial telegrams).

core.py is the *test* of the C filter: trajectory, earth rate and sensor error
models are written from DESIGN.md and docs/MODEL.md on their own, so nothing
here may import the C core or anything that wraps it.  May import: numpy,
pymap3d, the LCM types (aidnav.*_t), aidnav.cli; dumps.py also aidnav.can and
aidnav.serial (only when a dump is asked for).
"""
