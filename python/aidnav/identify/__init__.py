"""aidnav.identify: sensor error models identified from data (aidnav-identify).

  allan.py  static records: the Allan deviation of each sensor's error
            (allantools), white noise + first-order Gauss-Markov fitted with
            bootstrap intervals, the static checks, the INI keys it implies
  avar.py   the exact Allan variance of the sampled model, the weighted fit,
            the parametric bootstrap (numpy, scipy, allantools only)
  mle.py    maximum likelihood over log-parameters of a likelihood passed in
            (Hessian standard errors, profiles, "not identifiable"): the
            machinery of the mission mode, to be driven by the binding's
            batch log-likelihood (aidnav.Navigator, another branch); not yet
            a command
  cli.py    the command line (aidnav-identify MODE ...)

May import: numpy, scipy, allantools, matplotlib, aidnav.cli,
aidnav.report.navlog (the log reader), the LCM types; the C tools only as
programs (aidnav-smooth --print-config, via aidnav.cli.tool_path).  Never
the simulator (aidnav.sim): it is what the tests check this against.
"""
