"""Cold and warm start of a run: the whole-process wall time of ``auv-drake run SCENARIO``
(imports, build, simulation, figures and playback) first with an empty compiled-code cache, as
on the first run after an install, when the filter's kernels compile (``numba``'s
``NUMBA_CACHE_DIR`` pointed at a new folder), then again with that cache filled.

A scenario without the filter never loads the compiler, so its two times differ by noise only.
"""

import os
import subprocess
import sys
import tempfile
import time
from typing import Optional

#: The figures of :func:`start_times`.
START_KEYS = ("cold_start_s", "warm_start_s", "cold_start_extra_s")


def start_times(scenario: str, duration: Optional[float] = None) -> dict:
    """``cold_start_s`` and ``warm_start_s`` of ``auv-drake run scenario`` (a built-in name or
    a YAML file), each in a fresh process, and ``cold_start_extra_s``, their difference.
    ``duration``: override the scenario's, s. Raises RuntimeError with the run's error output if
    a run fails."""
    figures = {}
    with tempfile.TemporaryDirectory(prefix="auv_drake_start_") as folder:
        environment = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(folder, "compiled"))
        for start in ("cold", "warm"):
            command = [sys.executable, "-m", "auv_drake.cli", "run", scenario, "--quiet",
                       "--out", os.path.join(folder, start)]
            if duration is not None:
                command += ["--duration", repr(float(duration))]
            began = time.perf_counter()
            finished = subprocess.run(command, env=environment, capture_output=True, text=True)
            figures[f"{start}_start_s"] = time.perf_counter() - began
            if finished.returncode != 0:
                raise RuntimeError(f"{' '.join(command)} exited {finished.returncode}:\n"
                                   f"{finished.stderr}")
    figures["cold_start_extra_s"] = figures["cold_start_s"] - figures["warm_start_s"]
    return figures


def each_start_times(scenarios: dict, duration: Optional[float] = None, stream=None) -> dict:
    """{name: :func:`start_times` of scenario} for ``scenarios`` {name: scenario}, printing a
    line each to ``stream`` (None: silent)."""
    if stream is not None:
        print("  first run after install (compiled-code cache empty) and the next, whole "
              "process:", file=stream, flush=True)
    report = {}
    for name, scenario in scenarios.items():
        figures = report[name] = start_times(scenario, duration)
        if stream is not None:
            print(f"  {name:18s} cold {figures['cold_start_s']:6.2f} s, warm "
                  f"{figures['warm_start_s']:6.2f} s ({figures['cold_start_extra_s']:+.2f} s)",
                  file=stream, flush=True)
    return report
