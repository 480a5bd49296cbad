"""A run folder: every result of one run, written by the reporting step above the simulation.

:func:`write_run` writes a :class:`~auv_drake.simulation.run.RunResult` into a folder:

- ``log.npz``: every logged signal (names in ``diagram.CLOSED_LOOP_LOGGED_SIGNALS``, plus ``t``
  and ``thrust_limits``), so any figure can be redrawn without re-simulating;
- ``metrics.json``: the metrics of ``auv_drake.simulation.metrics`` plus seed, status, health,
  wall time, real-time factor and integrator statistics;
- ``scenario.yaml``: the exact scenario, loadable with ``auv-drake run DIR/scenario.yaml``; a run
  with swapped blocks (``block_replacements``) records them in its ``replaced_blocks`` (and in
  ``metrics.json``), and such a file is refused by ``auv-drake run`` (re-run it from Python with
  the same replacement);
- the paper's figures 2-5 (``auv_drake.viewer.plots``) and ``playback.html``
  (``auv_drake.viewer.playback``);
- ``diagram.svg``: the Drake system diagram (``GetGraphvizString``) rendered by Graphviz's
  ``dot``, or ``diagram.dot`` (its Graphviz text) when ``dot`` is not installed.

A diverged or interrupted run is written the same way, with its ``status`` in ``metrics.json``.

A run folder holds one run: :func:`write_run` first removes the result files of an earlier run
(``RUN_FILES``) and refuses a folder that holds anything else (:func:`prepare_run_folder`);
:func:`check_run_folder` makes the same checks without removing anything, for a caller that
wants to fail before simulating.
"""

import fnmatch
import json
import os
import shutil
import subprocess
import sys
from typing import List, Optional

import numpy as np

from auv_drake.model.validation import check_writable_folder, listed
from auv_drake.simulation.run import RunResult

#: Seconds the ``dot`` program may take to draw diagram.svg before the .dot text is kept instead.
DOT_TIMEOUT_S = 30.0


#: The files a run writes into its folder (glob patterns): what :func:`prepare_run_folder`
#: removes from an earlier run. A folder holding any other file is not a run folder.
RUN_FILES = ("log.npz", "metrics.json", "scenario.yaml", "fig*.png", "playback.html",
             "diagram.svg", "diagram.dot")


def _is_run_file(name: str) -> bool:
    return any(fnmatch.fnmatchcase(name, pattern) for pattern in RUN_FILES)


def check_run_folder(out_dir: str) -> List[str]:
    """Check that ``out_dir`` can take one run's results, creating it if needed, and return the
    names of an earlier run's files in it (``RUN_FILES``), without removing them.

    Raises ValueError naming the path when it is a file, cannot be written (a file is created
    and removed to find out), or holds anything but ``RUN_FILES`` (other files, sub-folders).
    """
    check_writable_folder(f"run folder {out_dir!r}", out_dir)
    names = sorted(os.listdir(out_dir))
    foreign = [name for name in names
               if not (_is_run_file(name) and os.path.isfile(os.path.join(out_dir, name)))]
    if foreign:
        raise ValueError(f"run folder {out_dir!r} holds files that are not a run's "
                         f"({listed(foreign)}); "
                         "choose an empty folder or an earlier run's folder (whose results are "
                         "replaced)")
    return names


def prepare_run_folder(out_dir: str, stream=None) -> List[str]:
    """:func:`check_run_folder`, then remove the earlier run's files it found (said on
    ``stream``); returns their names."""
    stream = stream or sys.stderr
    names = check_run_folder(out_dir)
    for name in names:
        os.remove(os.path.join(out_dir, name))
    if names:
        print(f"auv-drake: removed the earlier run's files from {out_dir}: {', '.join(names)}",
              file=stream)
    return names


def write_diagram(graphviz: str, out_dir: str, stream=None) -> Optional[str]:
    """Draw a diagram's Graphviz text into ``out_dir/diagram.svg`` with Graphviz's ``dot``;
    without ``dot`` (or if it fails), keep the text as ``diagram.dot`` and say so on ``stream``.
    Returns the path written (None for an empty ``graphviz``); never raises for ``dot``."""
    if not graphviz:
        return None
    stream = stream or sys.stderr
    svg_path = os.path.join(out_dir, "diagram.svg")
    dot = shutil.which("dot")
    problem = "Graphviz's `dot` is not installed (apt-get install graphviz)"
    if dot is not None:
        try:
            completed = subprocess.run([dot, "-Tsvg", "-o", svg_path], input=graphviz,
                                       text=True, capture_output=True, timeout=DOT_TIMEOUT_S)
            if completed.returncode == 0:
                return svg_path
            problem = f"`dot` failed: {completed.stderr.strip()[:200]}"
        except (OSError, subprocess.SubprocessError) as error:
            problem = f"`dot` failed: {error}"
        if os.path.exists(svg_path):
            os.remove(svg_path)
    dot_path = os.path.join(out_dir, "diagram.dot")
    with open(dot_path, "w") as handle:
        handle.write(graphviz)
    print(f"auv-drake: wrote diagram.dot instead of diagram.svg: {problem}", file=stream)
    return dot_path


def write_run(result: RunResult, out_dir: str, figures: bool = True, playback: bool = True,
              stream=None) -> dict:
    """Write a run folder (see the module doc); returns {artifact: path}.

    The folder is first made ready by :func:`prepare_run_folder` (an earlier run's files are
    removed; a folder holding other files raises ValueError). The log, metrics and scenario are
    written first, so a failure while drawing loses nothing.
    """
    stream = stream or sys.stderr
    prepare_run_folder(out_dir, stream=stream)
    paths = {}
    paths["log"] = os.path.join(out_dir, "log.npz")
    np.savez_compressed(paths["log"], **result.log)
    paths["scenario"] = os.path.join(out_dir, "scenario.yaml")
    with open(paths["scenario"], "w") as handle:
        handle.write(result.scenario.to_yaml())
    paths["metrics"] = os.path.join(out_dir, "metrics.json")
    metrics = dict(result.metrics)
    _write_json(metrics, paths["metrics"])
    artifact_errors = {}
    try:
        diagram_path = write_diagram(result.graphviz, out_dir, stream=stream)
        if diagram_path is not None:
            paths["diagram"] = diagram_path
    except Exception as error:  # The drawing failing must not lose the run.
        artifact_errors["diagram"] = f"{type(error).__name__}: {error}"
    if figures and len(result.log["t"]) > 1:
        try:
            from auv_drake.viewer.plots import write_paper_figures
            paths.update(write_paper_figures(result.log, out_dir, title=result.scenario.name))
        except Exception as error:  # A figure failing must not lose the run.
            artifact_errors["figures"] = f"{type(error).__name__}: {error}"
    if playback and len(result.log["t"]) > 1:
        try:
            from auv_drake.viewer.playback import write_playback_html
            paths["playback"] = os.path.join(out_dir, "playback.html")
            write_playback_html(paths["log"], paths["playback"])
        except Exception as error:
            paths.pop("playback", None)
            artifact_errors["playback"] = f"{type(error).__name__}: {error}"
    if artifact_errors:
        metrics["artifact_errors"] = artifact_errors
        for name, text in artifact_errors.items():
            print(f"warning: could not write {name}: {text}", file=stream)
        _write_json(metrics, paths["metrics"])
    return paths


def _write_json(data: dict, path: str):
    with open(path, "w") as handle:
        json.dump(data, handle, indent=2)
        handle.write("\n")
