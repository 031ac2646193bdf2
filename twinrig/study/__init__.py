"""Studies: many plan + simulate + metrics points from one study file (``twinrig sweep``),
in process or on a Dask cluster, and fitting a rig's model to a measured run
(``twinrig identify``).

- :mod:`twinrig.study.spec`: the study file (TOML) → :class:`~twinrig.study.spec.Study`.
- :mod:`twinrig.study.rigs`: what a study knows of each rig (fields, units, metrics, one point).
- :mod:`twinrig.study.points`: one point → one table row (what a worker runs).
- :mod:`twinrig.study.run`: the executors (in process, Dask), progress, resuming.
- :mod:`twinrig.study.folder`: the results folder (study.json, rows, Parquet and CSV).
- :mod:`twinrig.study.figures`: PNG figures and the Rerun recording.
- :mod:`twinrig.study.command`: the CLI's ``sweep`` and ``identify``.
"""
