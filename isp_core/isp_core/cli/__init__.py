"""Offline command-line tools (``isp-sim``): closed-loop runs, run directories, plots.

``isp_core.cli.sim`` is the entry point; ``rundir`` writes time series, metrics and the
merged parameters; ``plots`` draws the paper-style figures (matplotlib, Agg backend).
"""

__all__: list[str] = []
