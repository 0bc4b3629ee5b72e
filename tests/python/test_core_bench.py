"""atcsim-bench-core's grid and pool rows and its steal line (no timing is checked)."""

import itertools
import os
import re
import subprocess

from conftest import REPO

# Where bench/client_bench.py runs it from: the plain build. The sanitized
# builds of scripts/sanitize.sh leave the benches out, so ATCSIM_BUILD_DIR does not apply here.
BENCH_CORE = REPO / "build" / "atcsim-bench-core"

POOL_ARGS = ["--envs", "SA", "--aircraft", "20", "--neighbours", "4", "--seconds", "0.05",
             "--repeats", "1", "--pool-envs", "1,2", "--grid-aircraft", "none"]


def pool_rows(out):
    lines = out.splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("pool step"))
    rows = itertools.takewhile(str.strip, lines[header + 2:])  # the steal line follows a gap
    return lines[header + 1], [line.split() for line in rows]


def run(*extra):
    return subprocess.run([str(BENCH_CORE), *POOL_ARGS, *extra],
                          capture_output=True, text=True, check=True, timeout=120).stdout


def test_pool_rows_have_envs_rate_and_microseconds():
    columns, rows = pool_rows(run())
    assert "cold" not in columns and "touched" not in columns
    assert [row[0] for row in rows] == ["1", "2"]
    assert all(len(row) == 3 and float(row[1]) > 0 and float(row[2]) > 0 for row in rows)


def test_cold_kb_adds_the_cold_step_and_its_ratio_to_the_warm_one():
    columns, rows = pool_rows(run("--cold-kb", "256"))
    assert "256 KB touched before each" in columns
    for row in rows:
        assert len(row) == 5
        warm, cold = float(row[2]), float(row[3])
        ratio = float(re.fullmatch(r"\(([\d.]+)x\)", row[4]).group(1))
        # The microseconds are printed to one decimal, the ratio of the unrounded ones to two:
        # it must lie where unrounded times that print as these can put it. A fixed share of the
        # ratio does not: a single env's step, a microsecond or two, rounds by over 3% each way.
        assert warm > 0.05
        low, high = (cold - 0.05) / (warm + 0.05), (cold + 0.05) / (warm - 0.05)
        assert low - 0.005 <= ratio <= high + 0.005, (warm, cold, ratio)


def test_heap_per_env_precedes_the_pool_rows():
    out = run()
    match = re.search(r"heap per env, SA M=20 N=4, a pool of 128 \(malloc's count\): "
                      r"([\d.]+) KB once created, ([\d.]+) KB after a reset and 5 steps", out)
    assert match, out
    created, stepped = float(match.group(1)), float(match.group(2))
    # Stepping adds each env's simulator arrays and its share of the batch outputs: 20 agents'
    # observations of 36 floats alone are 2.8 KB.
    assert 0 < created < stepped
    assert stepped - created > 20 * 36 * 4 / 1024
    assert out.index("heap per env") < out.index("pool step")


def test_no_pool_rows_and_no_heap_line_with_pool_envs_none():
    out = subprocess.run([str(BENCH_CORE), "--envs", "SA", "--aircraft", "10", "--neighbours", "2",
                          "--seconds", "0.02", "--repeats", "1", "--pool-envs", "none",
                          "--grid-aircraft", "none"],
                         capture_output=True, text=True, check=True, timeout=120).stdout
    assert "pool step" not in out and "heap per env" not in out


def test_grid_rows_give_both_paths_for_each_count_before_the_pool_rows():
    out = subprocess.run([str(BENCH_CORE), *POOL_ARGS[:-1], "10,500"],
                         capture_output=True, text=True, check=True, timeout=120).stdout
    lines = out.splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("spatial grid"))
    assert lines[header + 1].split() == ["M", "all", "pairs", "us/agent", "grid", "us/agent",
                                         "speedup"]
    rows = [line.split() for line in lines[header + 2:header + 4]]
    assert [row[0] for row in rows] == ["10", "500"]
    for row in rows:
        all_pairs, all_us, grid, grid_us = map(float, row[1:5])
        assert min(all_pairs, all_us, grid, grid_us) > 0
        assert abs(float(row[5].rstrip("x")) - all_us / grid_us) < 0.02 * all_us / grid_us
    assert "BlueSky" in lines[header + 4]
    assert out.index("spatial grid") < out.index("pool step")


def test_the_hosts_steal_comes_last_after_a_gap():
    out = run()
    if not os.path.exists("/proc/stat"):
        assert "host steal" not in out
        return
    lines = out.rstrip("\n").splitlines()
    match = re.fullmatch(r"host steal during this run: (\d+)% of the CPU time wanted "
                         r"\(/proc/stat\)", lines[-1])
    assert match, out
    assert 0 <= int(match.group(1)) <= 100
    assert lines[-2] == ""
