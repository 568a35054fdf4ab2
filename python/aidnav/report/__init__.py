"""aidnav.report: what a navigator looks at after a mission.

cli.py is aidnav-report (the paper's figures and a summary of one smoothed
mission), montecarlo.py is aidnav-montecarlo (filter and smoother consistency
over simulated seeds), navlog.py the reader of navigation and truth logs they
share.  May import: numpy, scipy, matplotlib, pymap3d, the LCM types,
aidnav.cli; runs the C tools (aidnav-smooth, aidnav-sim) as programs, found by
aidnav.cli.tool_path, never by importing them.
"""
