"""aidnav.verify — Python side of aidnav-verify (the C tool in src/verify/).

figure: aidnav-verify-figure DIR, the figures of a verification run from its
table3.json and GeoJSON files (matplotlib).  Depends on aidnav.cli, numpy,
matplotlib; never on the C tool itself.
"""
