"""Regenerate the paper's evaluation (Tests 1-5, Table 3, Figs. 9-11) and go beyond it.

    hsr reproduce --out docs/results --plan     # the jobs and their estimated CPU time
    hsr reproduce --out docs/results            # the full protocol (hours on two cores)
    hsr reproduce --out /tmp/r --quick          # the whole pipeline on a tiny budget

See :mod:`hsr.reproduce.study` (what runs), :mod:`hsr.reproduce.jobs` (the cached units of
work), :mod:`hsr.reproduce.runner` (local processes or Ray) and :mod:`hsr.reproduce.report`
(tables and figures), :mod:`hsr.stats` (IQM, bootstrap and Wilson intervals, paired
differences); docs/reproduce.md for the protocol and docs/results/README.md for the results.
"""

from hsr.reproduce.jobs import Job, run_job
from hsr.reproduce.runner import BACKENDS, run_jobs
from hsr.reproduce.study import LOADED, RECIPE, SENSORS, Plan, Protocol, budget, plan, recipes, reproduce

__all__ = [
    "BACKENDS",
    "Job",
    "LOADED",
    "Plan",
    "Protocol",
    "RECIPE",
    "SENSORS",
    "budget",
    "plan",
    "recipes",
    "reproduce",
    "run_job",
    "run_jobs",
]
