"""Campaigns: many runs (scenarios x seeds x parameter grids x controllers), on one machine or a
Dask cluster, into one results table; and the reports built on them.

One module per job, importing one way (spec <- store, batching, progress <- execution <- report;
stopping <- execution):

- ``spec``: :class:`~auv_drake.campaigns.spec.RunSpec`, the ``--set KEY=V1,V2`` grammar,
  ``expand_campaign`` (scenarios x grid x seeds -> RunSpecs: a base scenario and typed settings
  each), ``run_scenarios`` (a worker's scenarios of RunSpecs), ``run_key`` and ``code_version``;
- ``store``: one flat row per run (``metrics_row``) and the campaign folder's ``ResultStore``
  (``results.jsonl``, ``results.csv``, ``results.parquet``);
- ``batching``: how the runs are grouped into batches of one diagram each (``plan_batches``,
  the automatic size, ``--batch-size``);
- ``execution``: ``execute_run`` (one run, in any worker) and ``run_campaign`` (resumable, on a
  process pool, in-process or on Dask);
- ``progress``: one line per finished run on stderr;
- ``report``: the controller comparison (``compare``) and the statistics over seeds;
- ``stopping``: Ctrl-C and SIGTERM (the first stops, the rest wait for the results to be
  kept; pool workers ignore both), and progress output whose reader went away.

``auv-drake sweep`` and ``auv-drake compare`` (``auv_drake.cli``) are the command-line faces.
"""
