"""Reporting: what a run leaves behind for people, above the simulation and the viewer.

- ``run_folder``: a run's folder (log, metrics, scenario, the paper's figures, playback, the
  Drake diagram's picture), :func:`~auv_drake.reporting.run_folder.write_run`.
"""
