"""Batch evaluation on Ray: grids of missions or tracker runs, one Ray task per run (``eventbot-batch``).

- :mod:`behaviors.batch.grid`: the runs a command names (worlds, seeds, profiles, ``--set key=v1,v2``, sweep files);
- :mod:`behaviors.batch.tasks`: what one Ray task does (one mission, one tracking run, one synthetic sequence);
- :mod:`behaviors.batch.runner`: Ray itself: local or a cluster, time limits, failures;
- :mod:`behaviors.batch.isolation`: each run in a process of its own, forked from a warm fork server
  (:mod:`behaviors.batch.warm_up`);
- :mod:`behaviors.batch.results`: the results table (JSON lines journal, Parquet, CSV), resumable;
- :mod:`behaviors.batch.report`: the summary per group (Wilson intervals, quantiles) and the figures;
- :mod:`behaviors.batch.cli`: ``eventbot-batch missions`` and ``eventbot-batch track``.

Nothing else in the project imports this package (its CLI and the benchmarks use it); it needs the ``[cluster]``
extra (Ray, pyarrow).
"""
