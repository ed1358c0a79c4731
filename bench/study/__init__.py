"""Calibration studies: many independent virtual experiments over a grid or sample of factors.

``calbench study SPEC.toml --out DIR`` (:mod:`bench.cli.study`). The modules,
in the order of the data flow:

- :mod:`bench.study.spec`: the study file (``calbench-study/1``) -> :class:`StudySpec`,
  with the settings of each kind from :mod:`bench.study.settings`;
- :mod:`bench.study.design`: the tasks (grid or random sample, replicates) and
  their seeds, derived from the study seed and each task's coordinates;
- :mod:`bench.study.robots`: the robots a study can use (the A4, any model TOML);
- :mod:`bench.study.static_task`, :mod:`bench.study.wear_task`: one virtual
  experiment each (truth drawn, data simulated, identification, validation);
- :mod:`bench.study.records`: the typed row a task returns;
- :mod:`bench.study.store`: the incremental SQLite result table, resume, CSV export;
- :mod:`bench.study.runner`: serial or Dask (embedded ``LocalCluster`` or a scheduler);
- :mod:`bench.study.summary`, :mod:`bench.study.figures`: the answers.

Nothing here imports dask or matplotlib at module level.
"""

__all__: list[str] = []
