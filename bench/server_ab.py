"""Two builds of atcsim-server side by side: batched throughput to Python from each, interleaved;
or, with --round-trip, the single-env round trip of client_bench.py's section 1 from each.

On a shared VM the speed drifts by 20% and more between minutes, so two builds timed one after
the other compare the minutes rather than the builds. This starts one server per build and thread
count and cycles through all of them in every round, one short cell each, so a drift reaches
every server alike; each cell keeps two requests of --envs envs in flight (as client_bench.py's
throughput rows do). It prints the median of each over the rounds, every cell, in how many
rounds the second build beat the first with the same thread count, and the share of the CPU time
the hypervisor gave to other guests in each round (client_bench.StealClock).

--round-trip times single-env SA steps (M = 20, N = 4) instead, one at a time as client_bench.py
does, against a --threads 1 server of each build and a raw ZeroMQ echo of the reply's size, in
alternating blocks of 250; it prints each one's median and p99, the steps' ratios to the echo, the
servers' own handle and send time per step (their stats), and in how many blocks the candidate's
median was the lower.

Usage: .venv/bin/python bench/server_ab.py BASELINE_BINARY CANDIDATE_BINARY [--envs 64]
                                           [--threads 1,2] [--rounds 6] [--seconds 1] [--socket]
       .venv/bin/python bench/server_ab.py BASELINE_BINARY CANDIDATE_BINARY --round-trip
                                           [--iterations 5000]
Keep a baseline with `cp build/atcsim-server /tmp/atcsim-server-before` before rebuilding.
"""

import argparse
import pathlib

import numpy as np

from atcsim import LocalServer
from client_bench import (EchoRoundTrip, ServerClock, StealClock, StepRoundTrip,
                          interleaved, percentiles, start_echo, steal_text, throughput)


def compare(binaries, envs, threads, rounds, seconds, shared_memory):
    """Agent-steps/s of every (binary index, thread count), one cell each per round, in the
    same order every round after a short warm-up cell each; and the host's steal share (None
    where unknown) of each round."""
    servers = {(b, t): LocalServer(bind="tcp://127.0.0.1:0", threads=t, binary=str(path))
               for b, path in enumerate(binaries) for t in threads}
    cells = {key: [] for key in servers}
    steal = []
    try:
        for server in servers.values():
            throughput(server.endpoint, envs, min(0.3, seconds), True, shared_memory=shared_memory)
        for _ in range(rounds):
            clock = StealClock()
            for key, server in servers.items():
                cells[key].append(throughput(server.endpoint, envs, seconds, True,
                                             shared_memory=shared_memory)[0])
            steal.append(clock.share())
    finally:
        for server in servers.values():
            server.stop()
    return cells, steal


BLOCK = 250  # round trips per block in --round-trip: interleaved()'s default


def compare_round_trips(binaries, iterations):
    """Per binary, then the echo: the samples of single-env round trips (nanoseconds, in blocks
    of BLOCK, interleaved) and, for the binaries, the server's (handle, send) microseconds a
    step; and the host's steal share over the run."""
    servers = [LocalServer(bind="tcp://127.0.0.1:0", threads=1, binary=str(path))
               for path in binaries]
    echo, echo_endpoint = start_echo()
    runners, clocks = [], []
    try:
        for server in servers:
            runners.append(StepRoundTrip(server.endpoint))
            clocks.append(ServerClock(server.endpoint))
        runners.append(EchoRoundTrip(echo_endpoint, runners[0].response_bytes))
        clock = StealClock()
        samples = interleaved(runners, iterations, BLOCK)
        steal = clock.share()
        own = [c.per_request_us() for c in clocks]
    finally:
        for runner in runners:
            runner.close()
        for c in clocks:
            c.close()
        echo.kill()
        echo.wait()
        for server in servers:
            server.stop()
    return samples, own, steal


def print_round_trips(names, samples, own, steal, iterations):
    print(f"single-env SA round trips (M=20, N=4), {iterations} each, tcp loopback, --threads 1, "
          f"blocks of {BLOCK} alternating:")
    echo_median, echo_p99 = percentiles(samples[-1])
    print(f"  {'raw zmq echo':<10} median {echo_median:7.1f} us   p99 {echo_p99:7.1f} us")
    for name, sample, (handle, send) in zip(names, samples, own):
        median, p99 = percentiles(sample)
        print(f"  {name:<10} median {median:7.1f} us   p99 {p99:7.1f} us   ratio "
              f"{median / echo_median:.2f}x / {p99 / echo_p99:.2f}x   server's own: handle "
              f"{handle:5.1f} us + send {send:5.1f} us")
    blocks = [np.median(np.reshape(s[:len(s) // BLOCK * BLOCK], (-1, BLOCK)), axis=1)
              for s in samples[:2]]
    wins = int(np.sum(blocks[1] < blocks[0]))
    print(f"  candidate's block median below the baseline's in {wins} of {len(blocks[0])} blocks;"
          f" host steal {steal_text(steal)}")


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("baseline", type=pathlib.Path, help="the atcsim-server to compare against")
    parser.add_argument("candidate", type=pathlib.Path, help="the atcsim-server under test")
    parser.add_argument("--envs", type=int, default=64, help="envs per request")
    parser.add_argument("--threads", default="1,2", help="server worker threads, comma-separated")
    parser.add_argument("--rounds", type=int, default=6, help="cells per server")
    parser.add_argument("--seconds", type=float, default=1.0, help="per cell")
    parser.add_argument("--socket", action="store_true",
                        help="replies on the socket (default: in shared memory)")
    parser.add_argument("--round-trip", action="store_true",
                        help="single-env round trips against an echo instead of throughput")
    parser.add_argument("--iterations", type=int, default=5000,
                        help="--round-trip: round trips per server and the echo")
    args = parser.parse_args()
    for path in (args.baseline, args.candidate):
        if not path.is_file():
            parser.error(f"{path}: no such file")
    try:
        threads = [int(t) for t in args.threads.split(",")]
    except ValueError:
        parser.error(f"--threads={args.threads}: must be comma-separated integers")
    if not threads or min(threads) < 1:
        parser.error(f"--threads={args.threads}: each must be at least 1")
    if args.envs < 1 or args.rounds < 1 or args.seconds <= 0:
        parser.error("--envs and --rounds must be at least 1 and --seconds above 0")
    if args.iterations < 2 * BLOCK:
        parser.error(f"--iterations={args.iterations}: must be at least {2 * BLOCK}")
    if args.round_trip:
        samples, own, steal = compare_round_trips((args.baseline, args.candidate),
                                                  args.iterations)
        print_round_trips(("baseline", "candidate"), samples, own, steal, args.iterations)
        return

    cells, steal = compare((args.baseline, args.candidate), args.envs, threads, args.rounds,
                           args.seconds, not args.socket)
    transport = "tcp loopback" if args.socket else "replies in shared memory"
    print(f"{args.envs} envs per request, two in flight, {transport}, {args.rounds} rounds of "
          f"{args.seconds:g} s cells, every server once per round (agent-steps/s, millions):")
    names = ("baseline", "candidate")
    for (b, t), rates in cells.items():
        print(f"  {names[b]:<9} --threads {t}  median {np.median(rates) / 1e6:6.2f}   cells "
              + " ".join(f"{r / 1e6:.2f}" for r in rates))
    for t in threads:
        wins = sum(c > b for b, c in zip(cells[(0, t)], cells[(1, t)]))
        ratio = np.median(cells[(1, t)]) / np.median(cells[(0, t)])
        print(f"  --threads {t}: candidate / baseline {ratio:.2f}x (medians); faster in {wins} of "
              f"{args.rounds} rounds")
    print("  host steal per round (of the CPU time wanted, given to other guests): " +
          " ".join(steal_text(share) for share in steal))


if __name__ == "__main__":
    main()
