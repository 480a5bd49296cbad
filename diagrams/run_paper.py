"""Reproduce the paper's simulation (Sec. IV): figures 2-5, metrics, log and playback.

    python diagrams/run_paper.py [--out runs/paper] [--scenario paper|paper-no-fault|FILE.yaml]

Equivalent to ``auv-drake run paper --out runs/paper``.
"""

import argparse
import sys

from auv_drake.cli import main as cli_main


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/paper")
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--seed", type=int, default=None)
    args = parser.parse_args(argv)
    command = ["run", args.scenario, "--out", args.out]
    if args.seed is not None:
        command += ["--seed", str(args.seed)]
    return cli_main(command)


if __name__ == "__main__":
    sys.exit(main())
