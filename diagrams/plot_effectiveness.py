"""Figure of the estimated effectiveness loss k_hat against the true k(t).

Usage: PYTHONPATH=. python diagrams/plot_effectiveness.py OUT.png RUN_DIR [RUN_DIR ...]
(each RUN_DIR a run of a scenario with ``effectiveness_estimator.enabled``; one panel per run,
one colour per thruster, true k dashed, flag rises marked).
"""

import argparse
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from auv_drake.simulation.logs import load_log  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", help="the figure's file (.png)")
    parser.add_argument("runs", nargs="+", help="run folders (or their log.npz)")
    args = parser.parse_args(argv)
    out, runs = args.out, args.runs
    folder = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(folder):
        parser.error(f"no folder {folder!r} for {out!r}")
    logs = []
    for run in runs:  # Every log read before any drawing: a bad one is named at once.
        try:
            logs.append(load_log(run, required=("effectiveness_estimate", "effectiveness_loss")))
        except ValueError as error:
            parser.error(str(error))
    figure, axes = plt.subplots(len(runs), 1, figsize=(8, 3 * len(runs)), squeeze=False)
    for axis, run, log in zip(axes[:, 0], runs, logs):
        t = log["t"]
        for i in range(4):
            colour = f"C{i}"
            axis.plot(t, log["effectiveness_estimate"][:, i], color=colour,
                      label=f"k_hat_{i + 1}")
            axis.plot(t, log["effectiveness_loss"][:, i], color=colour, linestyle="--")
            if "fault_flags" in log:
                up = log["fault_flags"][:, i] > 0.5
                rises = np.flatnonzero(up & ~np.r_[False, up[:-1]])
                axis.plot(t[rises], np.full(len(rises), 1.05), marker="v", color=colour,
                          linestyle="none")
        axis.set_title(run.rstrip("/").split("/")[-1])
        axis.set_ylabel("k (dashed: true)")
        axis.set_ylim(-0.05, 1.1)
        axis.grid(True, alpha=0.3)
        axis.legend(loc="upper left", ncol=4, fontsize=8)
    axes[-1, 0].set_xlabel("t (s)")
    figure.tight_layout()
    figure.savefig(out, dpi=110)
    return 0


if __name__ == "__main__":
    sys.exit(main())
