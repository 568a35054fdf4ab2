"""aidnav.identify: sensor error models identified from data (aidnav-identify).

  allan.py  static records: the Allan deviation of each sensor's error
            (allantools), white noise + first-order Gauss-Markov fitted with
            bootstrap intervals, the static checks, the INI keys it implies
  avar.py   the exact Allan variance of the sampled model, the weighted fit,
            the parametric bootstrap (numpy, scipy, allantools only)
  mle.py    maximum likelihood over log-parameters of a likelihood passed in
            (Hessian standard errors, profiles, "not identifiable")
  mission.py  the mission mode's likelihood: the binding's innovation
            log-likelihood per mission (samples decoded once per process,
            gate held), summed over the missions
  mission_cli.py  aidnav-identify mission (in process or on Dask)
  acceptance.py   the 20-seed acceptance run (make identify-montecarlo)
  cli.py    the command line (aidnav-identify MODE ...)

Run the mission mode: `aidnav-identify mission LOG... [--params KEY,...]
[--config F] [-o OUT.ini]` (docs/IDENTIFY.md).

May import: numpy, scipy, allantools, matplotlib, aidnav.cli, aidnav.binding,
aidnav.batch.dask_run (the mission mode's Dask engine),
aidnav.report.navlog (the log reader), the LCM types; the C tools only as
programs (aidnav-smooth --print-config, via aidnav.cli.tool_path).  Never
the simulator (aidnav.sim): it is what the tests check this against
(acceptance.py runs aidnav-sim as a program).
"""
