"""The client benchmark's measuring code against a real server: the figures it prints come from
what it claims to measure (no timing is checked)."""

import importlib.util
import math
import os
import re
import subprocess
import sys
import time

import pytest
import zmq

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


def test_client_work_steps_the_stub_only_and_closes_through_the_real_socket(server):
    work = bench.client_work(server.endpoint, number=50, repeats=2)
    assert list(work) == ["vector_env.step", "connection send + receive", "reply parse alone",
                          "parallel_env.step"]
    assert all(math.isfinite(us) and us > 0 for us in work.values())
    with Connection(server.endpoint) as conn:
        stats = conn.call("stats", pb.StatsRequest())
    # One real step for each env (the reply its stub replays); the timed ones never left the
    # process; both pools were closed over the real socket again.
    assert stats.env_steps == 2
    assert stats.pools == 0


def test_stub_socket_answers_each_request_with_the_next_reply():
    replies = [zmq.Frame(bytes([k])) for k in range(3)]
    socket = bench.StubSocket(replies)
    got = []
    for _ in range(5):
        socket.send(b"request")
        frame = socket.recv()
        assert frame.more is False
        got.append(frame.bytes)
    assert got == [b"\x00", b"\x01", b"\x02", b"\x00", b"\x01"]


def test_throughput_counts_agent_steps_and_cpu_per_request(server):
    rate, server_us, busy, cpu_us, per_request = bench.throughput(
        server.endpoint, 2, 0.3, True, server.process.pid)
    assert rate > 0 and server_us > 0 and 0 < busy
    # Two SA envs of 20 aircraft: at most 40 transitions a request, at least one.
    assert 1 <= per_request <= 40
    assert cpu_us is None or all(v >= 0 for v in cpu_us.values())


def test_shared_against_socket_measures_both_transports(server):
    figures = bench.shared_against_socket({1: server}, 0.2, rounds=1)
    assert set(figures) == {(n, 1) for n in bench.BATCH_SIZES}
    for transports in figures.values():
        for rate, cpu_us in transports:
            assert rate > 0
            assert cpu_us is None or set(cpu_us) == set(bench.CpuClock.GROUPS)
    with Connection(server.endpoint) as conn:
        stats = conn.call("stats", pb.StatsRequest())
    assert stats.pools == 0  # every cell closed its pool


def test_spinning_against_sleeping_measures_both_modes(server_factory):
    sleeping, spinning = server_factory(), server_factory(extra_args=["--spin-us", "200"])
    figures = bench.spinning_against_sleeping(sleeping, spinning, 0.2, rounds=1,
                                              batch_sizes=(2, 4))
    assert set(figures) == {2, 4}
    for modes in figures.values():
        for rate, steal in modes:
            assert rate > 0
            assert steal is None or 0 <= steal <= 1
    for each in (sleeping, spinning):
        with Connection(each.endpoint) as conn:
            stats = conn.call("stats", pb.StatsRequest())
        assert stats.env_steps > 0  # each mode stepped its own server
        assert stats.pools == 0  # and every cell closed its pool


def test_pinned_against_free_measures_every_mode(server):
    result = bench.pinned_against_free(server, str(bench.BUILD / "atcsim-server"), 0.1, rounds=1)
    if result is None:
        pytest.skip("one CPU: nothing to pin apart")
    server_cpu, client_cpu, figures = result
    assert server_cpu != client_cpu
    assert set(figures) == set(bench.BATCH_SIZES)
    for cells in figures.values():
        assert len(cells) == 4 and all(rate > 0 for rate in cells)  # free, --cpus, --io-cpus, shm


def test_cpu_clock_split_puts_a_busy_loop_in_user_time(server):
    clock = bench.CpuClock.create(server.process.pid, split=True)
    if clock is None:
        pytest.skip("no /proc: no per-thread CPU clock")
    assert clock.groups == tuple(f"{g} {kind}" for g in bench.CpuClock.GROUPS
                                 for kind in ("user", "sys"))
    # Arithmetic with a rare look at the clock: the loop makes next to no system calls.
    start = os.times().user
    while os.times().user - start < 0.3:
        sum(i * i for i in range(100_000))
    us = clock.per_request_us(1)
    # This process's user time was 0.3 s and more, nearly all of it this thread's (tick: 10 ms).
    assert us["client user"] >= 0.25e6
    assert us["client sys"] < us["client user"]
    assert all(v >= 0 for v in us.values())


def test_cpu_split_measures_both_transports_and_closes_its_pools(server):
    figures = load_bench_script("cpu_split").measure(server, 2, 0.2, 1)
    assert list(figures) == ["socket", "shared memory"]
    for rate, cpu in figures.values():
        assert rate > 0
        assert cpu is None or set(cpu) == {f"{g} {kind}" for g in bench.CpuClock.GROUPS
                                           for kind in ("user", "sys")}
    with Connection(server.endpoint) as conn:
        stats = conn.call("stats", pb.StatsRequest())
    assert stats.pools == 0


def test_core_speed_reads_the_env_rate_the_pool_rows_and_the_steal():
    rate, pool_us, steal = bench.core_speed(0.02, (1, 2))
    assert rate > 0
    assert sorted(pool_us) == [1, 2] and all(us > 0 for us in pool_us.values())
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
                         rf"\d+\.\d+x +server's own: handle +\d+\.\d+ us \+ send +\d+\.\d+ us\n",
                         out)
    assert re.search(r"candidate's block median below the baseline's in [0-2] of 2 blocks; "
                     r"host steal (\d+%|n/a)\n", out)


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


def test_round_trip_split_times_every_piece_and_closes_its_pool(server):
    split = load_bench_script("round_trip_split")
    echo, echo_endpoint = bench.start_echo()
    try:
        figures, payload, count, server_us = split.measure(server.endpoint, echo_endpoint, 250)
    finally:
        echo.kill()
        echo.wait()
    assert list(figures) == ["vector_env.step", "raw zmq echo", "vector_env.step, warm"]
    assert payload > 1000  # a single env's reply, at M = 20
    assert count == 250  # one measured block; the first is warm-up
    for pieces in figures.values():
        assert list(pieces) == list(split.PIECES)
        assert all(math.isfinite(us) and us >= 0 for us in pieces.values())
    assert list(server_us) == ["in these round trips", f"{split.QUEUED} steps queued"]
    for handle, send in server_us.values():
        assert 0 < handle < 10_000 and 0 < send < 10_000
    with Connection(server.endpoint) as conn:
        stats = conn.call("stats", pb.StatsRequest())
    assert stats.pools == 0  # closed through the real socket again
    # 2 blocks of 250 steps (the first warm-up), the queued bursts, the stub's recorded step and
    # the reply size's.
    assert stats.env_steps == 2 * 250 + split.QUEUED * split.QUEUED_BURSTS + 2


@pytest.mark.skipif(not {0, 1} <= os.sched_getaffinity(0), reason="needs CPUs 0 and 1")
def test_round_trip_split_pins_the_server_the_echo_and_itself():
    script = (
        "import os, sys, round_trip_split as s\n"
        "def started(make, pid_of):\n"
        "    def start(*args, **kwargs):\n"
        "        made = make(*args, **kwargs)\n"
        "        print(make.__name__, 'on', sorted(os.sched_getaffinity(pid_of(made))))\n"
        "        return made\n"
        "    return start\n"
        "s.start_echo = started(s.start_echo, lambda made: made[0].pid)\n"
        "s.LocalServer = started(s.LocalServer, lambda made: made.process.pid)\n"
        "real = s.measure\n"
        "def measure(endpoint, echo_endpoint, iterations):\n"
        "    print('client on', sorted(os.sched_getaffinity(0)))\n"
        "    return real(endpoint, echo_endpoint, iterations)\n"
        "s.measure = measure\n"
        "sys.argv = ['round_trip_split.py', '--iterations', '250', '--pin', 'split']\n"
        "s.main()\n")
    out = subprocess.run([sys.executable, "-c", script], cwd=REPO / "bench",
                         capture_output=True, text=True, check=True, timeout=120).stdout
    assert "client on [1]" in out
    assert "start_echo on [0]" in out and "LocalServer on [0]" in out
    assert "server and echo on CPU [0], this client on CPU [1]" in out
