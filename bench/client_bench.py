"""Client-side benchmark over loopback, in one run:

1. round trip of a single-env SA step (M = 20, N = 4) from Python: median and p99, against a raw
   ZeroMQ echo of a payload of the same size as the step response between the same pyzmq client
   and a trivial C++ echo server (atcsim-echo); with the server sleeping between requests (the
   default) and busy-polling for the next one (--spin-us), and with the client sleeping in recv
   or spinning; beside two floors on the same socket: prebuilt request bytes with the reply left
   undecoded (the server and the transport), and only parsed and viewed (any Python client); and
   an echo whose server spins as long as a step's handling takes (what the server's work alone
   costs a round trip on this machine); and the client's own Python work per step in a hot loop
   with the socket replaced by a stub (what the client alone costs, warm);
2. batched throughput in agent-steps per second delivered to the Python learner for 1, 16, 64 and
   256 envs per request (one request at a time, and two in flight), from a server with one
   worker thread and from one with two;
3. that figure as a fraction of the in-process core speed (atcsim-bench-core, same run);
4. the server's own time per request from its stats (handle_s, send_s), beside each figure:
   what of a round trip was the server's, and whether it bounds the throughput;
5. the CPU time per request of each side (the server's loop and its ZeroMQ I/O thread, the
   Python client and its I/O thread) with two in flight, and the throughput the machine's cores
   allow at that cost; beside it the pool's in-process step of the same batch on one thread
   (atcsim-bench-core --pool-envs, same run);
6. two in flight with replies in shared memory (what a client on the server's machine gets by
   default) against the socket (what every row above measures), interleaved, with the CPU per
   request of each side;
7. two in flight with the server on a CPU of its own and this client on the other (server --cpus;
   os.sched_setaffinity here), and with the server's I/O thread moved beside the client
   (--io-cpus), interleaved with the unpinned figure: what pinning is worth; then two in flight in
   shared memory with both sides spinning while they wait (server --spin-us, client spin_us)
   against both sleeping, interleaved;
8. beside every table, the share of the CPU time this machine's threads wanted that its
   hypervisor gave to other guests meanwhile ("steal" in /proc/stat): on a shared VM the figures
   fall as it rises.

Usage: .venv/bin/python bench/client_bench.py [--threads 1] [--seconds 2] [--iterations 5000]
                                             [--server-spin-us 200] [--round-trips-only]
"""

import argparse
import itertools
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
SPINNING_ROUNDS = 3  # cells per mode and batch size in the spinning-against-sleeping table
SPINNING_BATCH_SIZES = (16, 64, 256)  # one env's figure is the round trips' spinning rows
CLIENT_WORK_LOOPS = (7, 2000)  # best of this many timed loops of this many steps each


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

    def __init__(self, endpoint, spin_us):
        # Socket only: a single env's batch would take it anyway (SHARED_MEMORY_MIN_BYTES), and
        # so the pool makes no slots it would never use.
        self.env = atcsim.vector_env({"env": "SA", "num_aircraft": 20, "num_neighbours": 4}, 1,
                                     endpoint=endpoint, seed=1, spin_us=spin_us,
                                     shared_memory=False)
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


class BareRoundTrip:
    """The floor under StepRoundTrip: the same pool's step as prebuilt request bytes on the same
    socket, and the reply either left undecoded (what the server and the transport cost) or only
    parsed and viewed as the packed arrays (what any Python client pays), no bookkeeping."""

    def __init__(self, step: StepRoundTrip, decode: bool):
        pool = step.env._pool
        self.socket = step.env._connection._socket
        self.encoder = pool._step_encoder
        self.actions = [a.tobytes() for a in step.actions]
        self.layout = pool._packed_layouts[1] if decode else None
        self.ids = itertools.count(1 << 40)  # apart from the connection's own request ids

    def run(self, count, samples):
        socket, encoder, layout = self.socket, self.encoder, self.layout
        for k in range(count):
            t0 = time.perf_counter_ns()
            socket.send(encoder.encode(next(self.ids), self.actions[k % 64]))
            frame = socket.recv(copy=False)
            if layout is not None:
                response = pb.Response()
                response.ParseFromString(frame.bytes)  # as Connection does: faster than .buffer
                record = np.ndarray((), layout.dtype, response.step.packed)
                _ = [record[name] for name in layout.dtype.names]
            samples.append(time.perf_counter_ns() - t0)

    def close(self):
        pass


class EchoRoundTrip:
    """A payload to atcsim-echo and back, from the same pyzmq client."""

    def __init__(self, endpoint, size, spin_us):
        self.sock = zmq.Context.instance().socket(zmq.DEALER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.connect(endpoint)
        self.payload = b"x" * size
        self.spin_ns = int(spin_us * 1000)

    def run(self, count, samples):
        sock, spin_ns = self.sock, self.spin_ns
        for _ in range(count):
            t0 = time.perf_counter_ns()
            sock.send(self.payload, copy=False)
            reply = None
            deadline = time.perf_counter_ns() + spin_ns
            while spin_ns and reply is None and time.perf_counter_ns() < deadline:
                try:
                    reply = sock.recv(zmq.NOBLOCK, copy=False)
                except zmq.Again:
                    pass
            if reply is None:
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


class CpuClock:
    """CPU time of the server process and of this one, each split into its own threads (the
    request loop and workers; Python) and ZeroMQ's I/O threads, from /proc/PID/task/*/stat:
    where the time of a stretch of requests went, and how many requests the machine's cores
    could carry at that cost (Linux only: see ``create``)."""

    GROUPS = ("server", "server io", "client", "client io")

    def __init__(self, server_pid, split=False):
        """``split``: user and system time apart, as groups "<group> user" and "<group> sys"."""
        self.pids = {"server": server_pid, "client": os.getpid()}
        self.tick_s = 1.0 / os.sysconf("SC_CLK_TCK")
        self.split = split
        self.groups = (tuple(f"{g} {kind}" for g in self.GROUPS for kind in ("user", "sys"))
                       if split else self.GROUPS)
        self.start = self.read()

    def read(self):
        totals = dict.fromkeys(self.groups, 0.0)
        for side, pid in self.pids.items():
            for tid in os.listdir(f"/proc/{pid}/task"):
                try:
                    with open(f"/proc/{pid}/task/{tid}/comm") as f:
                        io = f.read().startswith("ZMQbg")
                    with open(f"/proc/{pid}/task/{tid}/stat") as f:
                        fields = f.read().rsplit(")", 1)[1].split()
                except OSError:  # a thread that ended meanwhile
                    continue
                group = side + " io" if io else side
                user, system = int(fields[11]), int(fields[12])  # utime, stime (ticks)
                if self.split:
                    totals[group + " user"] += user
                    totals[group + " sys"] += system
                else:
                    totals[group] += user + system
        return {k: v * self.tick_s for k, v in totals.items()}

    def per_request_us(self, requests):
        """Microseconds of CPU per request and group since construction."""
        end = self.read()
        return {k: (end[k] - self.start[k]) / requests * 1e6 for k in self.groups}

    @staticmethod
    def create(server_pid, split=False):
        """A clock, or None where /proc cannot be read."""
        try:
            return CpuClock(server_pid, split)
        except OSError:
            return None


def start_echo(busy_us=0.0, cpus=None):
    """An atcsim-echo on a free loopback port that spins busy_us before each echo, kept to
    ``cpus`` if given; returns the process and its endpoint."""
    pin = None if cpus is None else (lambda: os.sched_setaffinity(0, set(cpus)))
    echo = subprocess.Popen([str(BUILD / "atcsim-echo"), "tcp://127.0.0.1:*", f"{busy_us:.1f}"],
                            stdout=subprocess.PIPE, text=True, preexec_fn=pin)
    return echo, echo.stdout.readline().split("endpoint=")[1].strip()


class StubSocket:
    """Stands in for a Connection's DEALER socket: sends go nowhere, and each receive hands back
    the next of a cycle of recorded replies, made for the cycle of request ids the connection is
    given, so every reply answers the request just sent."""
    closed = False

    def __init__(self, replies):
        self._replies = itertools.cycle(replies)

    def send(self, payload, copy=True):
        pass

    def recv(self, flags=0, copy=True):
        return next(self._replies)


class StubbedConnection:
    """An env's connection with its socket swapped for a StubSocket that replays the reply to
    one real step of ``actions`` (its id rewritten for each of a cycle of 1 000 request ids);
    ``restore()`` puts the real socket back for the env's close."""

    def __init__(self, env, actions):
        self.connection = connection = env._connection
        frames = take_raw_reply(env, actions)
        assert len(frames) == 1, "a single-env reply is one frame"
        reply = pb.Response()
        reply.ParseFromString(frames[0])
        self.first = first = next(connection._ids)
        ids = range(first, first + 1000)
        self.replies = []
        for request_id in ids:
            reply.request_id = request_id
            # Real frames: the compiled decoder reads any buffer, and a zmq.Frame is one.
            self.replies.append(zmq.Frame(reply.SerializeToString()))
        self.socket, connection._socket = connection._socket, StubSocket(self.replies)
        connection._ids = itertools.cycle(ids)

    def restore(self):
        self.connection._socket = self.socket
        self.connection._ids = itertools.count(self.first + 1000)


def client_work(endpoint, repeats=CLIENT_WORK_LOOPS[0], number=CLIENT_WORK_LOOPS[1]):
    """The Python client's own work per single-env step, in a hot loop with the socket replaced
    by StubSocket (a reply recorded from the server, its id rewritten per request): the whole
    vector_env.step, the connection's send and receive (spliced request, parsed reply, no
    decode), the parse alone, and the whole parallel_env.step of the same env (its dicts of 20
    agents), in microseconds (best of ``repeats`` loops of ``number``)."""
    config = {"env": "SA", "num_aircraft": 20, "num_neighbours": 4}
    env = atcsim.vector_env(config, 1, endpoint=endpoint, seed=1, shared_memory=False)
    agents = None
    stubbed = []
    try:
        agents = atcsim.parallel_env(config, endpoint=endpoint, seed=1, shared_memory=False)
        env.reset()
        agents.reset()
        pool, connection = env._pool, env._connection
        actions = np.random.default_rng(0).uniform(-1, 1, env.action_space.shape).astype(
            np.float32)
        stubbed.append(StubbedConnection(env, actions))
        # A step of every agent, mid-episode: the replayed reply keeps all 20 in play.
        stubbed.append(StubbedConnection(agents, actions))
        by_agent = {a: actions[0, i] for i, a in enumerate(agents.possible_agents)}
        encoder, data = pool._step_encoder, actions.tobytes()
        stub = StubSocket(stubbed[0].replies[:1])
        loops = {
            "vector_env.step": lambda: env.step(actions),
            "connection send + receive": lambda: connection.recv_with_frames(
                connection.send_encoded(encoder, data)),
            "reply parse alone": lambda: pb.Response().ParseFromString(stub.recv().bytes),
            "parallel_env.step": lambda: agents.step(by_agent),
        }
        best = dict.fromkeys(loops, float("inf"))
        for _ in range(repeats):
            for label, loop in loops.items():
                t0 = time.perf_counter_ns()
                for _ in range(number):
                    loop()
                best[label] = min(best[label], (time.perf_counter_ns() - t0) / number / 1e3)
        return best
    finally:
        for s in stubbed:  # the real sockets back, so that the pools close on the server
            s.restore()
        env.close()
        if agents is not None:
            agents.close()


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


def throughput(endpoint, num_envs, seconds, pipelined, server_pid=None, shared_memory=False,
               cpu_split=False, spin_us=0.0):
    """Agent-steps per second with ``num_envs`` envs per request: one request at a time, or
    (pipelined) two in flight over a pool of twice as many envs, the second half stepping while
    the learner takes in the first (what step_async/step_wait are for); with the server's own
    microseconds per request, the share of the time it was busy, and (given the server's pid)
    the CPU microseconds per request of each side (CpuClock, user and system time apart with
    ``cpu_split``; None without /proc). ``spin_us``: the client busy-polls this long for each
    reply (Connection)."""
    pool_envs = 2 * num_envs if pipelined else num_envs
    env = atcsim.vector_env({"env": "SA", "num_aircraft": 20, "num_neighbours": 4}, pool_envs,
                            endpoint=endpoint, seed=2, shared_memory=shared_memory,
                            spin_us=spin_us)
    env.reset()
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (8,) + env.action_space.shape).astype(np.float32)
    half = num_envs
    first, second = list(range(half)), list(range(half, pool_envs))
    agent_steps, k = 0, 0
    clock = ServerClock(endpoint)
    cpu = CpuClock.create(server_pid, cpu_split) if server_pid else None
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
    cpu_us = cpu.per_request_us(requests) if cpu else None
    handle, send = clock.per_request_us()
    clock.close()
    env.close()
    # The share of the wall time the server was busy: near 1, the server bounds the figure.
    busy = (handle + send) * 1e-6 * requests / elapsed
    return agent_steps / elapsed, handle + send, busy, cpu_us, agent_steps / max(1, requests)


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
    and against two pinned ones while this process keeps to CPU B (of the first two CPUs it may
    use, A and B): one started with ``--cpus A`` (all of the server on A: its loop and I/O thread
    hand over on one core, and neither side's caches are the other's), and one with ``--cpus A
    --io-cpus B`` (the loop has A to itself; its I/O thread, which sends one reply while the loop
    steps the next batch, shares B with this client); and the first of them again with the
    replies in shared memory. The median agent-steps/s of each over ``rounds`` cells; None with
    one CPU."""
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        return None
    server_cpu, client_cpu = cpus[0], cpus[1]
    pinned = [LocalServer(bind="tcp://127.0.0.1:0", threads=1, binary=binary, cpus=[server_cpu],
                          io_cpus=io) for io in (None, [client_cpu])]
    figures = {n: ([], [], [], []) for n in BATCH_SIZES}
    try:
        for _ in range(rounds):
            for n in BATCH_SIZES:
                figures[n][0].append(throughput(free_server.endpoint, n, seconds, True)[0])
                before = pin_this_process({client_cpu})
                try:
                    for k, server in enumerate(pinned, 1):
                        figures[n][k].append(throughput(server.endpoint, n, seconds, True)[0])
                    figures[n][3].append(throughput(pinned[0].endpoint, n, seconds, True,
                                                    shared_memory=True)[0])
                finally:
                    pin_this_process(before)
    finally:
        for server in pinned:
            server.stop()
    return server_cpu, client_cpu, {n: [float(np.median(f)) for f in cells]
                                    for n, cells in figures.items()}


def shared_against_socket(servers, seconds, rounds=SHARED_ROUNDS, batch_sizes=BATCH_SIZES,
                          cpu_split=False):
    """Two in flight, for each batch size and server, alternately with replies on the socket
    and in shared memory: for each transport the median agent-steps/s over ``rounds`` cells
    and the mean CPU per request of each group of threads (CpuClock's groups, user and system
    apart with ``cpu_split``; None without /proc)."""
    cells = {(n, t): (([], []), ([], [])) for n in batch_sizes for t in servers}
    for _ in range(rounds):
        for (n, threads), transports in cells.items():
            server = servers[threads]
            for (rates, cpus), shared in zip(transports, (False, True)):
                rate, _, _, cpu_us, _ = throughput(server.endpoint, n, seconds, True,
                                                   server.process.pid, shared_memory=shared,
                                                   cpu_split=cpu_split)
                rates.append(rate)
                if cpu_us:
                    cpus.append(cpu_us)

    def summary(rates, cpus):
        mean_cpu = ({g: float(np.mean([c[g] for c in cpus])) for g in cpus[0]}
                    if cpus else None)
        return float(np.median(rates)), mean_cpu

    return {key: tuple(summary(*t) for t in transports) for key, transports in cells.items()}


def spinning_against_sleeping(sleeping, spinning, seconds, client_spin_us=1000.0,
                              rounds=SPINNING_ROUNDS, batch_sizes=SPINNING_BATCH_SIZES):
    """Two in flight with the replies in shared memory, for each batch size alternately with
    both sides sleeping while they wait (``sleeping``, a server without --spin-us, and a client
    without spin_us) and both busy-polling (``spinning``, a server started with --spin-us, and a
    client with ``client_spin_us``): for each the median agent-steps/s over ``rounds`` cells and
    the median of the cells' host steal (None where unknown). A vCPU that idles gives its host
    CPU back and waits for one when woken, which the guest counts as steal; a spinning one does
    not idle."""
    cells = {n: (([], []), ([], [])) for n in batch_sizes}
    for _ in range(rounds):
        for n, modes in cells.items():
            for (rates, steals), server, spin_us in zip(modes, (sleeping, spinning),
                                                         (0.0, client_spin_us)):
                clock = StealClock()
                rates.append(throughput(server.endpoint, n, seconds, True, shared_memory=True,
                                        spin_us=spin_us)[0])
                steals.append(clock.share())

    def summary(rates, steals):
        known = [x for x in steals if x is not None]
        return float(np.median(rates)), float(np.median(known)) if known else None

    return {n: tuple(summary(*mode) for mode in modes) for n, modes in cells.items()}


def core_speed(seconds, batch_sizes=BATCH_SIZES):
    """The in-process figures of atcsim-bench-core in this run: the env's agent-steps per second
    (SA M=20 N=4, one thread), the pool's microseconds per batched step by batch size, and the
    host's steal during it as text ("n/a" where it printed none)."""
    out = subprocess.run([str(BUILD / "atcsim-bench-core"), "--envs", "SA", "--aircraft", "20",
                          "--neighbours", "4", "--seconds", str(seconds),
                          "--pool-envs", ",".join(str(n) for n in batch_sizes)],
                         capture_output=True, text=True, check=True).stdout
    lines = out.splitlines()
    line = [l for l in lines if l.startswith("SA ")][0]
    pool_at = next(i for i, l in enumerate(lines) if l.startswith("pool step"))
    rows = itertools.takewhile(str.strip, lines[pool_at + 2:])  # up to the steal line's gap
    pool_us = {int(f[0]): float(f[2]) for f in (l.split() for l in rows)}
    steal = re.search(r"^host steal during this run: (\d+%)", out, re.MULTILINE)
    return (float(re.split(r"\s+", line.strip())[2]) * 1e6, pool_us,
            steal.group(1) if steal else "n/a")


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=1,
                        help="server worker threads for the round trips (the throughput table "
                             "runs 1 and 2)")
    parser.add_argument("--seconds", type=float, default=2.0, help="per throughput cell")
    parser.add_argument("--iterations", type=int, default=5000, help="round trips per figure")
    parser.add_argument("--server-spin-us", type=int, default=200,
                        help="--spin-us of the busy-polling server in the round-trip rows")
    parser.add_argument("--round-trips-only", action="store_true",
                        help="only the round-trip rows (section 1, under a minute), to repeat them")
    args = parser.parse_args()

    whole_run = StealClock()
    echo, echo_endpoint = start_echo()
    binary = str(BUILD / "atcsim-server")
    server = LocalServer(bind="tcp://127.0.0.1:0", threads=args.threads, binary=binary)
    spinning = LocalServer(bind="tcp://127.0.0.1:0", threads=args.threads, binary=binary,
                           extra_args=["--spin-us", str(args.server_spin_us)])
    try:
        print(f"round trip, one SA env (M=20, N=4), {args.iterations} steps, tcp loopback, "
              f"server --threads {args.threads}:")
        sleeping_echo_us = None  # the raw echo's median with the client sleeping in recv
        for client_spin in (0.0, 1000.0):
            print(f" client {'sleeps in recv' if not client_spin else 'spins up to 1 ms'}:")
            steps = [StepRoundTrip(server.endpoint, client_spin),
                     StepRoundTrip(spinning.endpoint, client_spin)]
            echoes = [EchoRoundTrip(echo_endpoint, steps[0].response_bytes, client_spin)
                      for _ in steps]
            # The floors (sleeping client only: they do not spin), and an echo whose server spins
            # as long as the step's server handles a step (measured here first): what any server
            # doing that much work would pay on this machine, sending no more than the echo.
            floors, busy_echo = [], None
            if not client_spin:
                warm = ServerClock(server.endpoint)
                steps[0].run(500, [])
                handle_us = warm.per_request_us()[0]
                warm.close()
                busy_echo, busy_endpoint = start_echo(handle_us)
                floors = [BareRoundTrip(steps[0], decode=False),
                          BareRoundTrip(steps[0], decode=True),
                          EchoRoundTrip(busy_endpoint, steps[0].response_bytes, 0.0)]
            clocks = [ServerClock(server.endpoint), ServerClock(spinning.endpoint)]
            steal = StealClock()
            try:
                # Two groups, each interleaved with an echo of its own: a busy-polling server
                # among the runners makes the echo beside it faster, not the step (88 against
                # 96 us in docs/benchmarks.md, "2026-12-18: the compiled decoder"), so the
                # sleeping server's ratio is measured without one.
                step_plain, raw, *floor = interleaved([steps[0], echoes[0]] + floors,
                                                      args.iterations)
                server_us = [clocks[0].per_request_us()]
                step_spin, raw_beside_spin = interleaved([steps[1], echoes[1]], args.iterations)
                server_us.append(clocks[1].per_request_us())
            finally:
                for runner in steps + echoes + clocks + floors:
                    runner.close()
                if busy_echo is not None:
                    busy_echo.terminate()
                    busy_echo.wait()
            raw_med, raw_p99 = percentiles(raw)
            if not client_spin:
                sleeping_echo_us = raw_med
            print(f"  {'raw zmq echo':<26} median {raw_med:7.1f} us   p99 {raw_p99:7.1f} us "
                  f"({steps[0].response_bytes} B payload each way)")
            rows = [("step, server sleeps", step_plain, raw)]
            if floor:
                rows += [("  floor: bytes, no decode", floor[0], raw),
                         ("  floor: parse + views", floor[1], raw),
                         (f"  echo, server busy {handle_us:.0f} us", floor[2], raw)]
            rows += [("raw echo, spinner's group", raw_beside_spin, None),
                     (f"step, server spins {args.server_spin_us} us", step_spin, raw_beside_spin)]
            for label, samples, baseline in rows:
                med, p99 = percentiles(samples)
                if baseline is None:
                    print(f"  {label:<26} median {med:7.1f} us   p99 {p99:7.1f} us")
                    continue
                base_med, base_p99 = percentiles(baseline)
                target = "" if label.startswith("  ") else " (target <= 1.3x)"
                print(f"  {label:<26} median {med:7.1f} us   p99 {p99:7.1f} us   "
                      f"ratio {med / base_med:4.2f}x / {p99 / base_p99:4.2f}x{target}")
            for label, (handle, send) in zip(("sleeping", "spinning"), server_us):
                print(f"  {label} server's own time per step (its stats, mean): handle "
                      f"{handle:5.1f} us + send {send:5.1f} us")
            print(f"  host steal during these round trips: {steal.text()} of the CPU time wanted")
        if args.round_trips_only:
            return
        # What of the round trip is the client's own Python, without the socket: the part the
        # floors above cannot separate from its cold caches.
        work = client_work(server.endpoint)
        print(" the client's own work per single-env step (20 aircraft), in a hot loop with the "
              "socket replaced by a stub that replays a recorded reply (best of %d x %d):"
              % CLIENT_WORK_LOOPS)
        for label, us in work.items():
            print(f"  {label:<26} {us:7.1f} us   ({us / sleeping_echo_us:4.2f}x the sleeping "
                  f"client's raw echo)")
        core, pool_us, core_steal = core_speed(1.0)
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
            cpu_rows = []
            for n in BATCH_SIZES:
                for threads, endpoint_server in servers.items():
                    endpoint, pid = endpoint_server.endpoint, endpoint_server.process.pid
                    steal = StealClock()
                    sync, sync_us, sync_busy, _, _ = throughput(endpoint, n, args.seconds, False)
                    piped, piped_us, piped_busy, cpu_us, per_request = throughput(
                        endpoint, n, args.seconds, True, pid)
                    best = max(sync, piped)
                    print(f"  {n:>12} {threads:>7} {sync / 1e6:7.2f}M {piped / 1e6:11.2f}M "
                          f"{best / core:9.2f}x   {sync_us:7.1f} ({sync_busy:4.0%}), "
                          f"{piped_us:7.1f} ({piped_busy:4.0%})   {steal.text():>10}")
                    if cpu_us:
                        cpu_rows.append((n, threads, piped, cpu_us, per_request))
            if cpu_rows:
                # Every thread of both processes shares the machine's cores: at this much CPU
                # per request they carry at most cores / total requests a second, whatever
                # overlaps with what.
                cores = len(os.sched_getaffinity(0))
                print(f"\nCPU per request with two in flight (us, from /proc; every thread of both "
                      f"processes shares the {cores} cores, which bounds the figure):")
                print(f"  {'envs/request':>12} {'threads':>7} {'server':>7} {'srv io':>7} "
                      f"{'client':>7} {'cli io':>7} {'total':>7}   {'got':>6} {'cores allow':>11}"
                      f"   {'pool step':>9}")
                for n, threads, piped, cpu_us, per_request in cpu_rows:
                    total = sum(cpu_us.values())
                    bound = per_request / (total * 1e-6 / cores) if total > 0 else float("inf")
                    print(f"  {n:>12} {threads:>7} " +
                          " ".join(f"{cpu_us[g]:7.1f}" for g in CpuClock.GROUPS) +
                          f" {total:7.1f}   {piped / 1e6:5.2f}M {bound / 1e6:10.2f}M"
                          f"   {pool_us[n]:9.1f}")
                print("  (pool step: atcsim-bench-core's in-process step of that many envs on one "
                      "thread, us; the server column less it is what serving a request adds)")
            steal = StealClock()
            shared = shared_against_socket(servers, args.seconds)
            print(f"\ntwo in flight, replies on the socket and in shared memory (the default with "
                  f"a local server), interleaved, median of {SHARED_ROUNDS} cells each; CPU per "
                  f"request (us, mean of the cells): total = server + its I/O thread, client + "
                  f"its I/O thread:")
            print(f"  {'envs/request':>12} {'threads':>7} {'socket':>8} {'shared memory':>15}   "
                  f"{'CPU socket':>22} {'CPU shared memory':>22}")

            def split(cpu_us):
                if not cpu_us:
                    return f"{'':>22}"
                server_side = cpu_us["server"] + cpu_us["server io"]
                client_side = cpu_us["client"] + cpu_us["client io"]
                return (f"{server_side + client_side:7.1f} = {server_side:5.1f} + "
                        f"{client_side:5.1f}")

            for (n, threads), ((socket_rate, socket_cpu), (shared_rate, shared_cpu)) in (
                    shared.items()):
                print(f"  {n:>12} {threads:>7} {socket_rate / 1e6:7.2f}M "
                      f"{shared_rate / 1e6:6.2f}M ({shared_rate / socket_rate:4.2f}x)   "
                      f"{split(socket_cpu)} {split(shared_cpu)}")
            print(f"  host steal during this table: {steal.text()} of the CPU time wanted")
            steal = StealClock()
            pinning = pinned_against_free(servers[1], binary, args.seconds)
            if pinning:
                a, b, figures = pinning
                print(f"\ntwo in flight, one server thread, free and pinned (every thread of this "
                      f"client on CPU {b}; server --cpus {a}, or --cpus {a} --io-cpus {b}), on the "
                      f"socket, and --cpus {a} with shared memory, interleaved, median of "
                      f"{PINNED_ROUNDS} cells each:")
                print(f"  {'envs/request':>12} {'free':>8} {'--cpus':>15} {'--io-cpus too':>15} "
                      f"{'--cpus, shm':>15}")
                for n, (free, *pinned) in figures.items():
                    print(f"  {n:>12} {free / 1e6:7.2f}M" +
                          "".join(f" {p / 1e6:6.2f}M ({p / free:4.2f}x)" for p in pinned))
                print(f"  host steal during this table: {steal.text()} of the CPU time wanted")
            spin = spinning_against_sleeping(server, spinning, args.seconds)
            print(f"\ntwo in flight, server --threads {args.threads}, replies in shared memory: "
                  f"both sides sleeping while they wait (the default) and both spinning (server "
                  f"--spin-us {args.server_spin_us}, client spin_us=1000), interleaved, median of "
                  f"{SPINNING_ROUNDS} cells each, with the median host steal of the cells:")
            print(f"  {'envs/request':>12} {'sleeping':>8} {'(steal)':>8} {'spinning':>16} "
                  f"{'(steal)':>8}")
            for n, ((slept, slept_steal), (spun, spun_steal)) in spin.items():
                print(f"  {n:>12} {slept / 1e6:7.2f}M {steal_text(slept_steal):>8} "
                      f"{spun / 1e6:7.2f}M ({spun / slept:4.2f}x) {steal_text(spun_steal):>8}")
        finally:
            for extra in servers.values():
                if extra is not server:
                    extra.stop()
        print(f"\nhost steal over the whole run: {whole_run.text()} of the CPU time wanted (what "
              f"of the CPU time this machine's threads wanted its hypervisor gave to other guests, "
              f"/proc/stat)")
    finally:
        server.stop()
        spinning.stop()
        echo.terminate()


if __name__ == "__main__":
    main()
