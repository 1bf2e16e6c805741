"""`drake-gait sweep`: Monte-Carlo robustness campaigns over a scenario, run on dask.distributed.

A sweep spec (YAML) names a base scenario and how to vary it: the object's true mass against
what the controller believes (the paper's Fig. 9 misjudged mass), friction, size and shape, a
push, sensor noise, the scenario seed. Every trial is a list of ``key.path=value`` overrides,
sampled deterministically from the spec's master seed, and runs as its own
``drake-gait run --set ...`` process on a dask worker: a process per trial is what lets a trial
that hangs be timed out and one that crashes be recorded, without taking the sweep down.

The client appends one row per trial to ``DIR/results.csv`` as the trials finish, so an
interrupted sweep loses only the trials that were running, and the same command resumes it.
``DIR/report.md`` and ``DIR/heatmap.png`` summarise the rows: the success rate overall, per
parameter bin and over two parameters, and the worst trials with their run directories.

The modules, in the order a sweep uses them: :mod:`.spec` reads and checks the spec (its form is
in that module's docstring) and draws the trials' overrides; :mod:`.running` prepares the sweep
directory (resuming the same sweep) and runs the trials on dask, a row each; :mod:`.results`
reads and writes results.csv and draws report.md and heatmap.png from it; :mod:`.compare` pairs
two sweeps' trials (``--compare``); :mod:`.command` is ``drake-gait sweep`` itself.
"""

from drake_gait.sweep.command import main
from drake_gait.sweep.spec import SweepError, load_spec, make_trials

__all__ = ["SweepError", "load_spec", "main", "make_trials"]
