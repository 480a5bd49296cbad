"""Linearise the ODIN plant at its operating points and print the report.

Usage: python diagrams/linearize_plant.py [--json] [--point NAME ...]
                                          [--parameters FILE.yaml]
(the same as `auv-drake linearize`).
"""

import sys

from auv_drake.analysis import main as analysis_main


def main(argv=None) -> int:
    return analysis_main(argv)


if __name__ == "__main__":
    sys.exit(main())
