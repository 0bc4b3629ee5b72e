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

Usage: .venv/bin/python bench/round_trip_split.py [--iterations 3000] [--threads 1]
"""

import argparse
import time

import numpy as np
import zmq

import atcsim
from atcsim import LocalServer
from client_bench import (BUILD, StealClock, StubbedConnection, start_echo, take_raw_reply)

BLOCK = 250  # round trips per block; the first block of each kind is warm-up
HOT_STEPS = 5000
PIECES = ("send side", "wait", "after the reply", "total")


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


def measure(endpoint, echo_endpoint, iterations):
    """Medians of each piece for the step, the echo and the warm step (the socket stubbed), the
    echo's payload in bytes, and how many round trips of each kind the medians are over."""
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
        for block in range(max(2, iterations // BLOCK + 1)):
            time_pieces(step, timed, BLOCK, steps if block else [])
            time_pieces(echo, timed_echo, BLOCK, echoes if block else [])
        connection._socket = timed._socket
        stubbed = StubbedConnection(env, actions[0])
        warm = connection._socket = TimedSocket(connection._socket)
        hot = []
        time_pieces(step, warm, HOT_STEPS // 5, [])  # the stub replays one reply whatever is sent
        time_pieces(step, warm, HOT_STEPS, hot)
        return {"vector_env.step": medians(steps), "raw zmq echo": medians(echoes),
                "vector_env.step, warm": medians(hot)}, len(payload), len(steps)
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
    args = parser.parse_args()
    server = LocalServer(bind="tcp://127.0.0.1:0", threads=args.threads,
                         binary=str(BUILD / "atcsim-server"))
    echo, echo_endpoint = start_echo()
    steal = StealClock()
    try:
        figures, payload, count = measure(server.endpoint, echo_endpoint, args.iterations)
    finally:
        echo.kill()
        echo.wait()
        server.stop()
    print(f"single-env round trip from Python, one SA env (M=20, N=4), tcp loopback, server "
          f"--threads {args.threads}, the client sleeping in recv; medians of "
          f"{count} round trips each, in blocks of {BLOCK} "
          f"in turn (us):")
    print(f"  {'':<24}" + "".join(f"{piece:>17}" for piece in PIECES))
    for label, pieces in figures.items():
        print(f"  {label:<24}" + "".join(f"{pieces[p]:17.1f}" for p in PIECES))
    print(f"  (the echo's payload: {payload} B each way; the warm step's socket is a stub that "
          f"replays the recorded reply, so its wait is the stub's)")
    print(f"host steal during the run: {steal.text()} of the CPU time wanted")


if __name__ == "__main__":
    main()
