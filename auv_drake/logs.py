"""Reading a run's signal loggers (Drake ``VectorLogSink``s) into plain arrays."""

from typing import Dict

import numpy as np


def logged_samples(loggers: Dict[str, object], root_context) -> Dict[str, np.ndarray]:
    """Every logger's samples as an array (rows are samples) and their times as ``t``."""
    log = {}
    times = None
    for name, logger in loggers.items():
        samples = logger.FindLog(root_context)
        data = samples.data().T.copy()
        sample_times = samples.sample_times().copy()
        if times is None:
            times = sample_times
        # Loggers publish together, but a run stopped mid-step may leave one a sample short.
        count = min(len(times), len(sample_times))
        times = times[:count]
        log[name] = data
    for name in log:
        log[name] = log[name][:len(times)]
    log["t"] = times
    return log
