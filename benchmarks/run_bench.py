"""Thin wrapper: ``python benchmarks/run_bench.py [CASE ...] [--repeat N] ...`` is
``smoothik bench`` (the code lives in ``smoothik/bench/`` so that it ships with the package)."""

from __future__ import annotations

import sys

from smoothik.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
