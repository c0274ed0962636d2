"""Solve-time benchmark: ``python benchmarks/run.py [--quick]`` (same as ``gmpc bench``).

Writes ``benchmarks/results.json`` and ``benchmarks/results.md`` and prints the table.
"""

import sys

from gmpc.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
