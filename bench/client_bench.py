"""Client-side benchmark over loopback, in one run:

1. round trip of a single-env SA step (M = 20, N = 4) from Python: median and p99, against a raw
   ZeroMQ echo of a payload of the same size as the step response between the same pyzmq client
   and a trivial C++ echo server (atcsim-echo), interleaved; with the server's own time per step
   from its stats;
2. batched throughput in agent-steps per second delivered to the Python learner for 1, 16, 64 and
   256 envs per request (one request at a time, and two in flight), from a server with one
   worker thread and from one with two, as a fraction of the in-process core speed
   (atcsim-bench-core, same run), with the server's own time per request and the share of the
   wall time it was busy;
3. two in flight with replies in shared memory (what a client on the server's machine gets by
   default) against the socket, interleaved;
4. two in flight with the server on a CPU of its own and this client on the other (server --cpus;
   os.sched_setaffinity here), on the socket and in shared memory, interleaved with the unpinned
   figure: what pinning is worth;
5. beside every table, the share of the CPU time this machine's threads wanted that its
   hypervisor gave to other guests meanwhile ("steal" in /proc/stat): on a shared VM the figures
   fall as it rises.

Usage: .venv/bin/python bench/client_bench.py [--threads 1] [--seconds 2] [--iterations 5000]
                                             [--round-trips-only]
"""

import argparse
import os
import pathlib
import re
import subprocess
import time

import numpy as np
import zmq

import atcsim
from atcsim import LocalServer
from atcsim._proto import pb
from atcsim.connection import Connection

BUILD = pathlib.Path(__file__).resolve().parents[1] / "build"
BATCH_SIZES = (1, 16, 64, 256)  # envs per request in the throughput rows
PINNED_ROUNDS = 3  # cells per mode and batch size in the pinned-against-free table
SHARED_ROUNDS = 3  # cells per transport, batch size and server in the shared-memory table


def percentiles(samples_ns):
    a = np.array(samples_ns) / 1000.0
    return float(np.median(a)), float(np.percentile(a, 99))


def take_raw_reply(env, actions):
    """Sends one step of ``actions`` through ``env``'s pool and takes the reply's frames off its
    socket directly, dropping the client's record of the request: raw bytes for the bench to
    size or replay, as the client would have received them."""
    pool, connection = env._pool, env._connection
    request = pool.step_async(actions)
    frames = connection._socket.recv_multipart()
    connection._outstanding.discard(request)
    pool._ids_in_flight.pop(request)
    return frames


class StepRoundTrip:
    """Single-env SA steps against one server, timed one round trip at a time."""

    def __init__(self, endpoint):
        # Socket only: a single env's batch would take it anyway (SHARED_MEMORY_MIN_BYTES), and
        # so the pool makes no slots it would never use.
        self.env = atcsim.vector_env({"env": "SA", "num_aircraft": 20, "num_neighbours": 4}, 1,
                                     endpoint=endpoint, seed=1, shared_memory=False)
        self.env.reset()
        self.actions = np.random.default_rng(0).uniform(
            -1, 1, (64,) + self.env.action_space.shape).astype(np.float32)
        self.k = 0
        # The size of one step response (its message and any tensor frame), for the echo payload.
        self.response_bytes = sum(len(f) for f in take_raw_reply(self.env, self.actions[0]))

    def run(self, count, samples):
        for _ in range(count):
            t0 = time.perf_counter_ns()
            self.env.step(self.actions[self.k % 64])
            samples.append(time.perf_counter_ns() - t0)
            self.k += 1

    def close(self):
        self.env.close()


class EchoRoundTrip:
    """A payload to atcsim-echo and back, from the same pyzmq client."""

    def __init__(self, endpoint, size):
        self.sock = zmq.Context.instance().socket(zmq.DEALER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.connect(endpoint)
        self.payload = b"x" * size

    def run(self, count, samples):
        sock = self.sock
        for _ in range(count):
            t0 = time.perf_counter_ns()
            sock.send(self.payload, copy=False)
            sock.recv(copy=False)
            samples.append(time.perf_counter_ns() - t0)

    def close(self):
        self.sock.close()


class StealClock:
    """The share of the CPU time this machine's threads wanted that its hypervisor gave to other
    guests instead, since construction: /proc/stat's "steal" ticks over steal plus busy ticks
    (every CPU together; idle and iowait ticks left out, since an idle vCPU has nothing to lose).
    On this project's 2-vCPU VM a 64-env cell's agent-steps/s fell as it rose (docs/benchmarks.md,
    "Much of the VM's slow phases is the host's steal time")."""

    PATH = "/proc/stat"

    def __init__(self):
        self.start = self.read()

    @classmethod
    def read(cls):
        """(steal, busy) ticks since boot, or None where /proc/stat has no steal field."""
        try:
            with open(cls.PATH) as f:
                fields = f.readline().split()
        except OSError:
            return None
        if len(fields) < 9 or fields[0] != "cpu":
            return None
        # user nice system idle iowait irq softirq steal (guest time is inside user already)
        user, nice, system, _, _, irq, softirq, steal = (int(v) for v in fields[1:9])
        return steal, user + nice + system + irq + softirq

    def share(self):
        """Stolen ticks over stolen plus busy ticks since construction, in [0, 1]; None where
        /proc/stat cannot tell or no such tick has passed."""
        end = self.read()
        if self.start is None or end is None:
            return None
        steal, busy = (e - s for e, s in zip(end, self.start))
        return steal / (steal + busy) if steal + busy > 0 else None

    def text(self):
        """The share so far as steal_text writes it."""
        return steal_text(self.share())


def steal_text(share):
    """A steal share as a percentage for a table, "n/a" where unknown (None)."""
    return "n/a" if share is None else f"{100 * share:.0f}%"


class ServerClock:
    """The server's own account of its time (StatsResponse.handle_s and send_s) over a stretch
    of requests, read on a connection of its own: what of a round trip the server spent."""

    def __init__(self, endpoint):
        self.connection = Connection(endpoint)
        self.start = self.read()

    def read(self):
        s = self.connection.call("stats", pb.StatsRequest())
        return s.requests, s.handle_s, s.send_s

    def per_request_us(self):
        """Mean handle and send microseconds per request since construction; the stats
        requests themselves are left out."""
        end = self.read()
        # `requests` counts the closing stats request, whose time is not in yet; the opening
        # one was counted before `start` was read, its few microseconds of time after.
        n = max(1, end[0] - self.start[0] - 1)
        return tuple((end[k] - self.start[k]) / n * 1e6 for k in (1, 2))

    def close(self):
        self.connection.close()


def start_echo():
    """An atcsim-echo on a free loopback port; returns the process and its endpoint."""
    echo = subprocess.Popen([str(BUILD / "atcsim-echo"), "tcp://127.0.0.1:*"],
                            stdout=subprocess.PIPE, text=True)
    return echo, echo.stdout.readline().split("endpoint=")[1].strip()


def interleaved(runners, iterations, block=250):
    """Round trips of every runner in alternating blocks, so a shared VM's drift over the run
    reaches each alike; the first block of each is warm-up and dropped."""
    samples = [[] for _ in runners]
    for runner in runners:
        runner.run(block, [])
    for _ in range(max(1, iterations // block)):
        for runner, out in zip(runners, samples):
            runner.run(block, out)
    return samples


def throughput(endpoint, num_envs, seconds, pipelined, shared_memory=False):
    """Agent-steps per second with ``num_envs`` envs per request: one request at a time, or
    (pipelined) two in flight over a pool of twice as many envs, the second half stepping while
    the learner takes in the first (what step_async/step_wait are for); with the server's own
    microseconds per request and the share of the time it was busy."""
    pool_envs = 2 * num_envs if pipelined else num_envs
    env = atcsim.vector_env({"env": "SA", "num_aircraft": 20, "num_neighbours": 4}, pool_envs,
                            endpoint=endpoint, seed=2, shared_memory=shared_memory)
    env.reset()
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (8,) + env.action_space.shape).astype(np.float32)
    half = num_envs
    first, second = list(range(half)), list(range(half, pool_envs))
    agent_steps, k = 0, 0
    clock = ServerClock(endpoint)
    t0 = time.perf_counter()
    if pipelined:
        pending = env.step_async(actions[0][:half], first)
        while time.perf_counter() - t0 < seconds:
            other = env.step_async(actions[k % 8][half:], second)
            _, _, _, _, info = env.step_wait(pending)
            agent_steps += int(info["active"].sum())
            pending = env.step_async(actions[k % 8][:half], first)
            _, _, _, _, info = env.step_wait(other)
            agent_steps += int(info["active"].sum())
            k += 1
        env.step_wait(pending)
    else:
        while time.perf_counter() - t0 < seconds:
            _, _, _, _, info = env.step(actions[k % 8])
            agent_steps += int(info["active"].sum())
            k += 1
    elapsed = time.perf_counter() - t0
    requests = 2 * k + 1 if pipelined else k
    handle, send = clock.per_request_us()
    clock.close()
    env.close()
    # The share of the wall time the server was busy: near 1, the server bounds the figure.
    busy = (handle + send) * 1e-6 * requests / elapsed
    return agent_steps / elapsed, handle + send, busy


def pin_this_process(cpus):
    """Restricts every thread of this process (Python's, ZeroMQ's I/O thread, BLAS's) to
    ``cpus``; threads started later inherit it from theirs. Returns the mask to restore."""
    before = os.sched_getaffinity(0)
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), cpus)
        except OSError:  # a thread that ended meanwhile
            pass
    return before


def pinned_against_free(free_server, binary, seconds, rounds=PINNED_ROUNDS):
    """Two in flight from one server thread, each batch size alternately against the free server
    and against one started with ``--cpus A`` while this process keeps to CPU B (of the first
    two CPUs it may use), on the socket and in shared memory. The median agent-steps/s of each
    (free, pinned socket, pinned shared memory) over ``rounds`` cells; None with one CPU."""
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        return None
    server_cpu, client_cpu = cpus[0], cpus[1]
    pinned = LocalServer(bind="tcp://127.0.0.1:0", threads=1, binary=binary, cpus=[server_cpu])
    figures = {n: ([], [], []) for n in BATCH_SIZES}
    try:
        for _ in range(rounds):
            for n in BATCH_SIZES:
                figures[n][0].append(throughput(free_server.endpoint, n, seconds, True)[0])
                before = pin_this_process({client_cpu})
                try:
                    for k, shared in ((1, False), (2, True)):
                        figures[n][k].append(throughput(pinned.endpoint, n, seconds, True,
                                                        shared_memory=shared)[0])
                finally:
                    pin_this_process(before)
    finally:
        pinned.stop()
    return server_cpu, client_cpu, {n: [float(np.median(f)) for f in cells]
                                    for n, cells in figures.items()}


def shared_against_socket(servers, seconds, rounds=SHARED_ROUNDS, batch_sizes=BATCH_SIZES):
    """Two in flight, for each batch size and server, alternately with replies on the socket
    and in shared memory: for each transport the median agent-steps/s over ``rounds`` cells."""
    cells = {(n, t): ([], []) for n in batch_sizes for t in servers}
    for _ in range(rounds):
        for (n, threads), transports in cells.items():
            for rates, shared in zip(transports, (False, True)):
                rates.append(throughput(servers[threads].endpoint, n, seconds, True,
                                        shared_memory=shared)[0])
    return {key: tuple(float(np.median(r)) for r in transports)
            for key, transports in cells.items()}


def core_speed(seconds):
    """The in-process figures of atcsim-bench-core in this run: the env's agent-steps per second
    (SA M=20 N=4, one thread) and the host's steal during it as text ("n/a" where it printed
    none)."""
    out = subprocess.run([str(BUILD / "atcsim-bench-core"), "--envs", "SA", "--aircraft", "20",
                          "--neighbours", "4", "--seconds", str(seconds)],
                         capture_output=True, text=True, check=True).stdout
    line = [l for l in out.splitlines() if l.startswith("SA ")][0]
    steal = re.search(r"^host steal during this run: (\d+%)", out, re.MULTILINE)
    return float(re.split(r"\s+", line.strip())[2]) * 1e6, steal.group(1) if steal else "n/a"


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=1,
                        help="server worker threads for the round trips (the throughput table "
                             "runs 1 and 2)")
    parser.add_argument("--seconds", type=float, default=2.0, help="per throughput cell")
    parser.add_argument("--iterations", type=int, default=5000, help="round trips per figure")
    parser.add_argument("--round-trips-only", action="store_true",
                        help="only the round-trip rows (section 1, under a minute), to repeat them")
    args = parser.parse_args()

    whole_run = StealClock()
    echo, echo_endpoint = start_echo()
    binary = str(BUILD / "atcsim-server")
    server = LocalServer(bind="tcp://127.0.0.1:0", threads=args.threads, binary=binary)
    try:
        print(f"round trip, one SA env (M=20, N=4), {args.iterations} steps, tcp loopback, "
              f"server --threads {args.threads}:")
        step = StepRoundTrip(server.endpoint)
        raw_echo = EchoRoundTrip(echo_endpoint, step.response_bytes)
        clock, steal = ServerClock(server.endpoint), StealClock()
        try:
            steps, raw = interleaved([step, raw_echo], args.iterations)
            handle, send = clock.per_request_us()
        finally:
            for runner in (step, raw_echo, clock):
                runner.close()
        raw_med, raw_p99 = percentiles(raw)
        med, p99 = percentiles(steps)
        print(f"  {'raw zmq echo':<14} median {raw_med:7.1f} us   p99 {raw_p99:7.1f} us "
              f"({step.response_bytes} B payload each way)")
        print(f"  {'step':<14} median {med:7.1f} us   p99 {p99:7.1f} us   ratio "
              f"{med / raw_med:4.2f}x / {p99 / raw_p99:4.2f}x (target <= 1.5x at the median)")
        print(f"  the server's own time per step (its stats, mean): handle {handle:5.1f} us + "
              f"send {send:5.1f} us")
        print(f"  host steal during these round trips: {steal.text()} of the CPU time wanted")
        if args.round_trips_only:
            return
        core, core_steal = core_speed(1.0)
        # A server per thread count: a second worker pays on some machines (its half of a big
        # batch fits its own core's cache) and not on others.
        servers = {t: server if t == args.threads else
                   LocalServer(bind="tcp://127.0.0.1:0", threads=t, binary=binary) for t in (1, 2)}
        try:
            print("\nbatched throughput to Python, SA M=20 N=4 (agent-steps/s; server us/request "
                  "from its stats, and the share of the wall time it was busy):")
            print(f"  in-process core, one thread: {core / 1e6:6.2f} M (host steal {core_steal})")
            print(f"  {'envs/request':>12} {'threads':>7} {'sync':>8} {'2 in flight':>12} "
                  f"{'best/core':>10}   server us (busy): sync, 2 in flight      host steal")
            for n in BATCH_SIZES:
                for threads, each in servers.items():
                    steal = StealClock()
                    sync, sync_us, sync_busy = throughput(each.endpoint, n, args.seconds, False)
                    piped, piped_us, piped_busy = throughput(each.endpoint, n, args.seconds, True)
                    best = max(sync, piped)
                    print(f"  {n:>12} {threads:>7} {sync / 1e6:7.2f}M {piped / 1e6:11.2f}M "
                          f"{best / core:9.2f}x   {sync_us:7.1f} ({sync_busy:4.0%}), "
                          f"{piped_us:7.1f} ({piped_busy:4.0%})   {steal.text():>10}")
            steal = StealClock()
            shared = shared_against_socket(servers, args.seconds)
            print(f"\ntwo in flight, replies on the socket and in shared memory (the default with "
                  f"a local server), interleaved, median of {SHARED_ROUNDS} cells each:")
            print(f"  {'envs/request':>12} {'threads':>7} {'socket':>8} {'shared memory':>15}")
            for (n, threads), (socket_rate, shared_rate) in shared.items():
                print(f"  {n:>12} {threads:>7} {socket_rate / 1e6:7.2f}M "
                      f"{shared_rate / 1e6:6.2f}M ({shared_rate / socket_rate:4.2f}x)")
            print(f"  host steal during this table: {steal.text()} of the CPU time wanted")
            steal = StealClock()
            pinning = pinned_against_free(servers[1], binary, args.seconds)
            if pinning:
                a, b, figures = pinning
                print(f"\ntwo in flight, one server thread, free and pinned (every thread of this "
                      f"client on CPU {b}, server --cpus {a}), on the socket and in shared "
                      f"memory, interleaved, median of {PINNED_ROUNDS} cells each:")
                print(f"  {'envs/request':>12} {'free':>8} {'--cpus':>15} {'--cpus, shm':>15}")
                for n, (free, *pinned) in figures.items():
                    print(f"  {n:>12} {free / 1e6:7.2f}M" +
                          "".join(f" {p / 1e6:6.2f}M ({p / free:4.2f}x)" for p in pinned))
                print(f"  host steal during this table: {steal.text()} of the CPU time wanted")
        finally:
            for extra in servers.values():
                if extra is not server:
                    extra.stop()
        print(f"\nhost steal over the whole run: {whole_run.text()} of the CPU time wanted (what "
              f"of the CPU time this machine's threads wanted its hypervisor gave to other guests, "
              f"/proc/stat)")
    finally:
        server.stop()
        echo.terminate()


if __name__ == "__main__":
    main()
