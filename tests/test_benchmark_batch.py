"""scripts/benchmark_batch.py, run small as a user would: it prints a rate for every case and
writes them to bench_batch.json, finite and positive, with the parent's ceiling; bad
arguments give one ``error:`` line. No rate is asserted: speed belongs to the benchmark."""

from __future__ import annotations

import json
import math
import subprocess
import sys

from dh_models import REPO

BENCHMARK = REPO / "scripts" / "benchmark_batch.py"


def test_a_small_run_writes_every_rate(tmp_path):
    done = subprocess.run([sys.executable, str(BENCHMARK), "--poses", "32", "--rounds", "1",
                           "--out", str(tmp_path)], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    data = json.loads((tmp_path / "bench_batch.json").read_text())
    expected = {"solver, 1 / mean time", "ceiling processes, 1 / parent CPU",
                "solver, 1 / CPU time", "solve_many, 1 worker, 1 / CPU time",
                *(f"{what}, {w} worker(s)" for what in ("solve_many", "solve_ik.py")
                  for w in (1, 2))}
    assert set(data["medians"]) == expected
    assert all(math.isfinite(v) and v > 0 for v in data["medians"].values())
    assert all(name in done.stdout for name in expected)


def test_bad_arguments_give_one_error_line():
    done = subprocess.run([sys.executable, str(BENCHMARK), "--poses", "3"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.startswith("error: ") and done.stderr.count("\n") == 1
