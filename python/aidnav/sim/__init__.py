"""aidnav.sim: the mission simulator (aidnav-sim: cli.py), the raw-dump writer
(dumps.py: the simulated sensors as a CAN dump and serial telegrams) and the
seabed objects with their sidescan picks (objects.py, --objects: works from
the NAV_TRUTH of the written log, for aidnav-verify; imports aidnav.lcmio,
the LCM types and numpy only).

core.py is the *test* of the C filter: trajectory, earth rate and sensor error
models are written from DESIGN.md and docs/MODEL.md on their own, so nothing
here may import the C core or anything that wraps it.  May import: numpy,
pymap3d, the LCM types (aidnav.*_t), aidnav.cli; dumps.py also aidnav.can and
aidnav.serial (only when a dump is asked for).
"""
