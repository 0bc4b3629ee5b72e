"""The client benchmark's measuring code against a real server: the figures it prints come from
what it claims to measure (no timing is checked)."""

import importlib.util
import re
import subprocess
import sys
import time

import pytest

from atcsim._proto import pb
from atcsim.connection import Connection
from conftest import REPO


def load_bench_script(name):
    """bench/<name>.py as a module; it is registered by name, as the other scripts import it."""
    spec = importlib.util.spec_from_file_location(name, REPO / "bench" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(name, module)
    spec.loader.exec_module(module)
    return module


bench = load_bench_script("client_bench")


def test_throughput_counts_agent_steps_and_the_servers_time(server):
    rate, server_us, busy = bench.throughput(server.endpoint, 2, 0.3, True)
    assert rate > 0 and server_us > 0 and 0 < busy


def test_shared_against_socket_measures_both_transports(server):
    figures = bench.shared_against_socket({1: server}, 0.2, rounds=1)
    assert set(figures) == {(n, 1) for n in bench.BATCH_SIZES}
    assert all(rate > 0 for rates in figures.values() for rate in rates)
    with Connection(server.endpoint) as conn:
        stats = conn.call("stats", pb.StatsRequest())
    assert stats.pools == 0  # every cell closed its pool


def test_pinned_against_free_measures_every_mode(server):
    result = bench.pinned_against_free(server, str(bench.BUILD / "atcsim-server"), 0.1, rounds=1)
    if result is None:
        pytest.skip("one CPU: nothing to pin apart")
    server_cpu, client_cpu, figures = result
    assert server_cpu != client_cpu
    assert set(figures) == set(bench.BATCH_SIZES)
    for cells in figures.values():
        assert len(cells) == 3 and all(rate > 0 for rate in cells)  # free, --cpus, --cpus and shm


def test_core_speed_reads_the_env_rate_and_the_steal():
    rate, steal = bench.core_speed(0.02)
    assert rate > 0
    assert re.fullmatch(r"\d+%|n/a", steal)


def test_steal_clock_reads_this_machines_ticks():
    ticks = bench.StealClock.read()
    if ticks is None:
        pytest.skip("no /proc/stat steal field here: the other tests cover the parse")
    steal, busy = ticks
    assert steal >= 0 and busy > 0  # counted since boot
    clock = bench.StealClock()
    deadline = time.monotonic() + 5
    while clock.share() is None and time.monotonic() < deadline:
        pass  # busy until a tick passes
    share = clock.share()
    assert share is not None and 0 <= share <= 1
    assert re.fullmatch(r"\d+%", clock.text())


def test_steal_clock_takes_the_stolen_share_of_the_busy_and_stolen_ticks(tmp_path, monkeypatch):
    stat = tmp_path / "stat"
    monkeypatch.setattr(bench.StealClock, "PATH", str(stat))
    # user nice system idle iowait irq softirq steal guest guest_nice; then a per-CPU line
    stat.write_text("cpu  10 0 10 70 0 0 0 10 5 0\ncpu0 5 0 5 35 0 0 0 5 0 0\n")
    clock = bench.StealClock()
    assert clock.start == (10, 20)  # steal; user + nice + system + irq + softirq
    assert clock.share() is None  # no tick since
    stat.write_text("cpu  10 0 10 170 0 0 0 10 5 0\n")
    assert clock.share() is None  # idle ticks only: nothing wanted, nothing lost
    # 20 user, 10 system and 10 stolen ticks more (and idle and iowait ones, left out).
    stat.write_text("cpu  30 0 20 130 40 0 0 20 5 0\n")
    assert clock.share() == 0.25
    assert clock.text() == "25%"


def test_steal_clock_says_so_where_the_kernel_has_no_steal_field(tmp_path, monkeypatch):
    stat = tmp_path / "stat"
    stat.write_text("cpu  10 0 10 70\n")
    monkeypatch.setattr(bench.StealClock, "PATH", str(stat))
    assert bench.StealClock().share() is None and bench.StealClock().text() == "n/a"
    monkeypatch.setattr(bench.StealClock, "PATH", str(tmp_path / "missing"))
    assert bench.StealClock().text() == "n/a"


def test_server_ab_prints_both_builds_and_the_comparison():
    binary = REPO / "build" / "atcsim-server"
    out = subprocess.run([sys.executable, str(REPO / "bench" / "server_ab.py"), str(binary),
                          str(binary), "--envs", "2", "--threads", "1,2", "--rounds", "2",
                          "--seconds", "0.2"],
                         capture_output=True, text=True, check=True, timeout=120).stdout
    assert "2 envs per request, two in flight, replies in shared memory, 2 rounds" in out
    for build in ("baseline", "candidate"):
        for threads in (1, 2):
            assert re.search(rf"{build} +--threads {threads} +median +\d+\.\d+ +cells "
                             rf"\d+\.\d+ \d+\.\d+\n", out)
    for threads in (1, 2):
        assert re.search(rf"--threads {threads}: candidate / baseline \d+\.\d+x \(medians\); "
                         rf"faster in [0-2] of 2 rounds", out)
    assert re.search(r"host steal per round \(.*\): (\d+%|n/a) (\d+%|n/a)\n", out)


def test_server_ab_round_trip_times_both_builds_against_the_echo():
    binary = REPO / "build" / "atcsim-server"
    out = subprocess.run([sys.executable, str(REPO / "bench" / "server_ab.py"), str(binary),
                          str(binary), "--round-trip", "--iterations", "500"],
                         capture_output=True, text=True, check=True, timeout=120).stdout
    assert ("single-env SA round trips (M=20, N=4), 500 each, tcp loopback, --threads 1, "
            "blocks of 250 alternating:") in out
    assert re.search(r"raw zmq echo median +\d+\.\d+ us +p99 +\d+\.\d+ us\n", out)
    for build in ("baseline", "candidate"):
        assert re.search(rf"{build} +median +\d+\.\d+ us +p99 +\d+\.\d+ us +ratio \d+\.\d+x / "
                         rf"\d+\.\d+x\n", out)
    assert re.search(r"candidate's block median below the baseline's in [0-2] of 2 blocks; "
                     r"host steal (\d+%|n/a)\n", out)


def test_server_ab_drives_each_build_with_the_client_it_names(tmp_path):
    """--baseline-client: the baseline's cells run in a worker that imports that client (here a
    copy of this tree's that says which it is), the candidate's in one that imports this
    tree's; a directory that holds no client is refused."""
    import shutil

    copy = tmp_path / "client_py"
    shutil.copytree(REPO / "client_py" / "atcsim", copy / "atcsim")
    marker = tmp_path / "imported"
    with open(copy / "atcsim" / "__init__.py", "a") as f:
        f.write(f"\nopen({str(marker)!r}, 'w').write(__file__)\n")
    binary = str(REPO / "build" / "atcsim-server")
    out = subprocess.run([sys.executable, str(REPO / "bench" / "server_ab.py"), binary, binary,
                          "--baseline-client", str(copy), "--envs", "2", "--threads", "1",
                          "--rounds", "1", "--seconds", "0.1"],
                         capture_output=True, text=True, check=True, timeout=120).stdout
    assert "--threads 1: candidate / baseline" in out
    assert marker.read_text().startswith(str(copy))
    run = subprocess.run([sys.executable, str(REPO / "bench" / "server_ab.py"), binary, binary,
                          "--candidate-client", str(tmp_path / "nothing")],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and "not a client_py directory" in run.stderr


def test_server_ab_refuses_too_few_round_trips():
    binary = str(REPO / "build" / "atcsim-server")
    run = subprocess.run([sys.executable, str(REPO / "bench" / "server_ab.py"), binary, binary,
                          "--round-trip", "--iterations", "499"],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    assert "--iterations=499: must be at least 500" in run.stderr


def test_server_ab_names_a_missing_binary(tmp_path):
    missing = tmp_path / "no-such-server"
    run = subprocess.run([sys.executable, str(REPO / "bench" / "server_ab.py"), str(missing),
                          str(REPO / "build" / "atcsim-server")],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    assert f"{missing}: no such file" in run.stderr
