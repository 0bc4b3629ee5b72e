"""Where a single-env round trip's time goes, as the Python client sees it.

The client bench's floors say what the server and the transport add to a raw ZeroMQ echo; this
splits each round trip into its pieces. For ``vector_env.step`` of one SA env (M = 20, N = 4):
the send side (from the call to the socket's receive: the actions, the request's splice, the
send, the pending-reply bookkeeping), the wait in the socket's receive, and the work after the
reply (parse, decode, the info dict). For a raw echo of a payload as large as the step's reply,
from the same pyzmq client to atcsim-echo: its send and its wait. Blocks of steps and echoes
alternate, so that a shared VM's drift reaches both alike. Beside them the same
``vector_env.step`` with the socket replaced by a stub that replays the recorded reply: the same
Python warm, whose difference from the round trip's is what its thread pays for having slept.
Then the server's own account of its time per step (its stats): in those round trips, and with
16 steps queued, so that it handles each straight after the last with its caches warm.

``--pin split`` keeps the server and the echo to CPU 0 and this client to CPU 1, ``--pin one``
all of them to CPU 0: whether keeping the threads apart, or together, shortens the hops.

Usage: .venv/bin/python bench/round_trip_split.py [--iterations 3000] [--threads 1]
                                                  [--pin free|split|one]
"""

import argparse
import os
import time

import numpy as np
import zmq

import atcsim
from atcsim import LocalServer
from client_bench import (BUILD, ServerClock, StealClock, StubbedConnection, start_echo,
                          take_raw_reply)

BLOCK = 250  # round trips per block; the first block of each kind is warm-up
HOT_STEPS = 5000
PIECES = ("send side", "wait", "after the reply", "total")
QUEUED = 16  # steps in flight in the server's warm figure: its --max-queued-requests default
QUEUED_BURSTS = 25
# --pin: (the CPUs of the server and the echo, this client's), or None for the scheduler's choice.
PINNING = {"free": None, "split": ({0}, {1}), "one": ({0}, {0})}


class TimedSocket:
    """A socket (or a stub of one) whose receives note when they started and ended."""

    def __init__(self, socket):
        self._socket = socket
        self.before = self.after = 0

    def send(self, payload, copy=True):
        return self._socket.send(payload, copy=copy)

    def recv(self, flags=0, copy=True):
        self.before = time.perf_counter_ns()
        frame = self._socket.recv(flags, copy=copy)
        self.after = time.perf_counter_ns()
        return frame

    def __getattr__(self, name):  # setsockopt, close, closed...: the socket's own
        return getattr(self._socket, name)


def time_pieces(round_trip, timed, count, rows):
    """``count`` calls of ``round_trip(k)``, which must receive through ``timed``, each as (send
    side, wait, after the reply, total) in nanoseconds."""
    for k in range(count):
        t0 = time.perf_counter_ns()
        round_trip(k)
        t1 = time.perf_counter_ns()
        rows.append((timed.before - t0, timed.after - timed.before, t1 - timed.after, t1 - t0))


def medians(rows):
    """The median of each piece, in microseconds."""
    return dict(zip(PIECES, np.median(np.array(rows), axis=0) / 1000.0))


def queued_server_us(env, endpoint, actions):
    """The server's mean handle and send microseconds per step when ``QUEUED`` steps wait in its
    queue, over ``QUEUED_BURSTS`` bursts: its own time with warm caches."""
    pool = env._pool
    clock = ServerClock(endpoint)
    try:
        for burst in range(QUEUED_BURSTS):
            sent = [pool.step_async(actions[(burst + k) % len(actions)]) for k in range(QUEUED)]
            for request_id in sent:
                pool.wait(request_id)
        return clock.per_request_us()
    finally:
        clock.close()


def measure(endpoint, echo_endpoint, iterations):
    """Medians of each piece for the step, the echo and the warm step (the socket stubbed), the
    echo's payload in bytes, how many round trips of each kind the medians are over, and the
    server's (handle, send) microseconds per step in those round trips and with steps queued."""
    env = atcsim.vector_env({"env": "SA", "num_aircraft": 20, "num_neighbours": 4}, 1,
                            endpoint=endpoint, seed=1, shared_memory=False)
    sock = zmq.Context.instance().socket(zmq.DEALER)
    stubbed = None
    try:
        sock.setsockopt(zmq.LINGER, 0)
        sock.connect(echo_endpoint)
        env.reset()
        actions = np.random.default_rng(0).uniform(
            -1, 1, (64,) + env.action_space.shape).astype(np.float32)
        payload = b"x" * sum(len(f) for f in take_raw_reply(env, actions[0]))
        connection = env._connection
        timed = connection._socket = TimedSocket(connection._socket)
        timed_echo = TimedSocket(sock)

        def step(k):
            env.step(actions[k % len(actions)])

        def echo(k):
            timed_echo.send(payload, copy=False)
            timed_echo.recv(copy=False)

        steps, echoes = [], []
        clock = ServerClock(endpoint)
        try:
            for block in range(max(2, iterations // BLOCK + 1)):
                time_pieces(step, timed, BLOCK, steps if block else [])
                time_pieces(echo, timed_echo, BLOCK, echoes if block else [])
            server_us = {"in these round trips": clock.per_request_us()}
        finally:
            clock.close()
        connection._socket = timed._socket
        server_us[f"{QUEUED} steps queued"] = queued_server_us(env, endpoint, actions)
        stubbed = StubbedConnection(env, actions[0])
        warm = connection._socket = TimedSocket(connection._socket)
        hot = []
        time_pieces(step, warm, HOT_STEPS // 5, [])  # the stub replays one reply whatever is sent
        time_pieces(step, warm, HOT_STEPS, hot)
        return ({"vector_env.step": medians(steps), "raw zmq echo": medians(echoes),
                 "vector_env.step, warm": medians(hot)}, len(payload), len(steps), server_us)
    finally:
        if stubbed is not None:
            stubbed.restore()  # the real socket back, so that the pool closes on the server
        sock.close()
        env.close()


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=3000, help="round trips of each kind")
    parser.add_argument("--threads", type=int, default=1, help="server worker threads")
    parser.add_argument("--pin", choices=sorted(PINNING), default="free",
                        help="CPUs of the server and echo, and of this client (see above)")
    args = parser.parse_args()
    pinning = PINNING[args.pin]
    if pinning is not None and not set().union(*pinning) <= os.sched_getaffinity(0):
        parser.error(f"--pin {args.pin} needs CPUs {sorted(set().union(*pinning))}; this process "
                     f"may run on {sorted(os.sched_getaffinity(0))}")
    server_cpus = sorted(pinning[0]) if pinning else None
    server = LocalServer(bind="tcp://127.0.0.1:0", threads=args.threads,
                         binary=str(BUILD / "atcsim-server"), cpus=server_cpus)
    echo, echo_endpoint = start_echo(cpus=server_cpus)
    if pinning is not None:
        # Before the first socket: the ZeroMQ context's I/O thread inherits it.
        os.sched_setaffinity(0, pinning[1])
    steal = StealClock()
    try:
        figures, payload, count, server_us = measure(server.endpoint, echo_endpoint,
                                                     args.iterations)
    finally:
        echo.kill()
        echo.wait()
        server.stop()
    placement = ("" if pinning is None else
                 f", server and echo on CPU {server_cpus}, this client on CPU "
                 f"{sorted(pinning[1])}")
    print(f"single-env round trip from Python, one SA env (M=20, N=4), tcp loopback, server "
          f"--threads {args.threads}{placement}, the client sleeping in recv; medians of "
          f"{count} round trips each, in blocks of {BLOCK} "
          f"in turn (us):")
    print(f"  {'':<24}" + "".join(f"{piece:>17}" for piece in PIECES))
    for label, pieces in figures.items():
        print(f"  {label:<24}" + "".join(f"{pieces[p]:17.1f}" for p in PIECES))
    print(f"  (the echo's payload: {payload} B each way; the warm step's socket is a stub that "
          f"replays the recorded reply, so its wait is the stub's)")
    print("the server's own time per step (its stats, mean, us):")
    for label, (handle, send) in server_us.items():
        print(f"  {label:<24} handle {handle:6.1f}   send {send:6.1f}")
    print(f"host steal during the run: {steal.text()} of the CPU time wanted")


if __name__ == "__main__":
    main()
