"""Sweeps: Monte-Carlo and grid campaigns of HIL runs, on dask.distributed (``difftrack sweep``).

- :mod:`~hil_sim.sweep.spec` and :mod:`~hil_sim.sweep.axes`: ``SPEC.toml``, validated before anything runs;
- :mod:`~hil_sim.sweep.plan`: the runs, their seeds, draws and ids;
- :mod:`~hil_sim.sweep.task`: one run on a worker (with its deadline);
- :mod:`~hil_sim.sweep.engine`: the fan-out every bench uses (an embedded
  ``LocalCluster``, a Dask scheduler, or this process);
- :mod:`~hil_sim.sweep.results`, :mod:`~hil_sim.sweep.summary`,
  :mod:`~hil_sim.sweep.plots`, :mod:`~hil_sim.sweep.markdown`: the outputs;
- :mod:`~hil_sim.sweep.core`: the sweep itself; :mod:`~hil_sim.sweep.cli`: the command.
"""
