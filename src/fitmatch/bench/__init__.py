"""Experiment runner: grids of (dataset x method x parameters x seeds) on Dask, and the report.

* :mod:`~fitmatch.bench.grid`: TOML grid files -> :class:`~fitmatch.bench.grid.Task` list.
* :mod:`~fitmatch.bench.tasks`: the registry of task functions (method name -> function).
* :mod:`~fitmatch.bench.runner`: :func:`~fitmatch.bench.runner.run_grid` (resumable, fault
  tolerant, any ``concurrent.futures``-shaped executor; local Dask cluster by default).
* :mod:`~fitmatch.bench.report`: one HTML page of every table beside the papers' numbers.

CLI: ``fitmatch bench GRID.toml --out DIR`` and ``fitmatch report DIR --out REPORT``.
"""
