"""Two builds of atcsim-server side by side, each driven by its own Python client: batched
throughput from each, interleaved; or, with --round-trip, the single-env round trip of
client_bench.py's section 1 from each.

On a shared VM the speed drifts by 20% and more between minutes, so two builds timed one after
the other compare the minutes rather than the builds. This starts one server per build and thread
count and cycles through all of them in every round, one short cell each, so a drift reaches
every server alike; each cell keeps two requests of --envs envs in flight (as client_bench.py's
throughput rows do). It prints the median of each over the rounds, every cell, in how many
rounds the second build beat the first with the same thread count, and the share of the CPU time
the hypervisor gave to other guests in each round (client_bench.StealClock).

A build may speak another protocol version than this tree's client: --baseline-client and
--candidate-client name the client_py directory that drives each (default: this tree's). Each
build's cells run in a worker process of its own that imports that client and runs
client_bench.py's cells, which use only what every version of the client has, so the comparison
measures the server and the client of each build together.

--round-trip times single-env SA steps (M = 20, N = 4) instead, one at a time, against a
--threads 1 server of each build and a raw ZeroMQ echo of the candidate's reply size, in
alternating blocks of 250; it prints each one's median and p99, the steps' ratios to the echo,
and in how many blocks the candidate's median was the lower.

Usage: .venv/bin/python bench/server_ab.py BASELINE_BINARY CANDIDATE_BINARY [--envs 64]
                                           [--threads 1,2] [--rounds 6] [--seconds 1] [--socket]
                                           [--baseline-client DIR] [--candidate-client DIR]
       .venv/bin/python bench/server_ab.py BASELINE_BINARY CANDIDATE_BINARY --round-trip
                                           [--iterations 5000]
Keep a baseline with `cp build/atcsim-server /tmp/atcsim-server-before` before rebuilding, and
for a protocol change its client too (`cp -r client_py /tmp/client-before`).
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve()
CLIENT = HERE.parents[1] / "client_py"


# ---- the worker: one build's client, commands on stdin, answers on stdout (JSON lines) ----

def worker_main():
    # client_bench imports atcsim, and so this build's client (PYTHONPATH); its cells use only
    # what every version of the client has.
    from client_bench import StepRoundTrip, throughput

    round_trips = {}  # endpoint -> its StepRoundTrip
    for line in sys.stdin:
        command = json.loads(line)
        op = command["op"]
        if op == "throughput":
            answer = throughput(command["endpoint"], command["envs"], command["seconds"], True,
                                shared_memory=command["shared_memory"])[0]
        elif op == "round_trips":
            endpoint = command["endpoint"]
            if endpoint not in round_trips:
                round_trips[endpoint] = StepRoundTrip(endpoint)
            answer = []
            round_trips[endpoint].run(command["count"], answer)
        else:
            answer = {"error": f"unknown op {op!r}"}
        print(json.dumps(answer), flush=True)
    for runner in round_trips.values():
        runner.close()


class Worker:
    """A worker process that drives servers with the client in ``client_dir``."""

    def __init__(self, client_dir):
        env = dict(os.environ, PYTHONPATH=str(client_dir))
        self.process = subprocess.Popen([sys.executable, str(HERE), "--worker"], env=env,
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)

    def ask(self, **command):
        self.process.stdin.write(json.dumps(command) + "\n")
        self.process.stdin.flush()
        line = self.process.stdout.readline()
        if not line:
            raise RuntimeError(f"the worker for {command} exited with {self.process.wait()}")
        return json.loads(line)

    def close(self):
        self.process.stdin.close()
        self.process.wait(timeout=60)


# ---- the comparison ----

def compare(binaries, clients, envs, threads, rounds, seconds, shared_memory):
    """Agent-steps/s of every (build index, thread count), one cell each per round, in the
    same order every round after a short warm-up cell each; and the host's steal share (None
    where unknown) of each round."""
    from atcsim import LocalServer
    from client_bench import StealClock

    workers = [Worker(client) for client in clients]
    servers = {(b, t): LocalServer(bind="tcp://127.0.0.1:0", threads=t, binary=str(path))
               for b, path in enumerate(binaries) for t in threads}
    cells = {key: [] for key in servers}
    steal = []

    def cell(key, cell_seconds):
        return workers[key[0]].ask(op="throughput", endpoint=servers[key].endpoint, envs=envs,
                                   seconds=cell_seconds, shared_memory=shared_memory)

    try:
        for key in servers:
            cell(key, min(0.3, seconds))
        for _ in range(rounds):
            clock = StealClock()
            for key in servers:
                cells[key].append(cell(key, seconds))
            steal.append(clock.share())
    finally:
        for worker in workers:
            worker.close()
        for server in servers.values():
            server.stop()
    return cells, steal


BLOCK = 250  # round trips per block in --round-trip: client_bench.interleaved()'s default


def compare_round_trips(binaries, clients, iterations):
    """Per build, then the echo: the samples of single-env round trips (nanoseconds, in blocks
    of BLOCK, interleaved); and the host's steal share over the run."""
    from atcsim import LocalServer
    from client_bench import EchoRoundTrip, StealClock, StepRoundTrip, start_echo

    servers = [LocalServer(bind="tcp://127.0.0.1:0", threads=1, binary=str(path))
               for path in binaries]
    workers = [Worker(client) for client in clients]
    echo, echo_endpoint = start_echo()
    try:
        sizer = StepRoundTrip(servers[1].endpoint)  # this tree's client: the candidate's reply
        echo_runner = EchoRoundTrip(echo_endpoint, sizer.response_bytes)
        sizer.close()
        samples = [[] for _ in range(len(servers) + 1)]
        for worker, server in zip(workers, servers):  # warm-up blocks, dropped
            worker.ask(op="round_trips", endpoint=server.endpoint, count=BLOCK)
        echo_runner.run(BLOCK, [])
        clock = StealClock()
        for _ in range(max(1, iterations // BLOCK)):
            for k, (worker, server) in enumerate(zip(workers, servers)):
                samples[k] += worker.ask(op="round_trips", endpoint=server.endpoint, count=BLOCK)
            echo_runner.run(BLOCK, samples[-1])
        steal = clock.share()
        echo_runner.close()
    finally:
        for worker in workers:
            worker.close()
        echo.kill()
        echo.wait()
        for server in servers:
            server.stop()
    return samples, steal


def print_round_trips(names, samples, steal, iterations):
    from client_bench import percentiles, steal_text

    print(f"single-env SA round trips (M=20, N=4), {iterations} each, tcp loopback, --threads 1, "
          f"blocks of {BLOCK} alternating:")
    echo_median, echo_p99 = percentiles(samples[-1])
    print(f"  {'raw zmq echo':<10} median {echo_median:7.1f} us   p99 {echo_p99:7.1f} us")
    for name, sample in zip(names, samples):
        median, p99 = percentiles(sample)
        print(f"  {name:<10} median {median:7.1f} us   p99 {p99:7.1f} us   ratio "
              f"{median / echo_median:.2f}x / {p99 / echo_p99:.2f}x")
    blocks = [np.median(np.reshape(s[:len(s) // BLOCK * BLOCK], (-1, BLOCK)), axis=1)
              for s in samples[:2]]
    wins = int(np.sum(blocks[1] < blocks[0]))
    print(f"  candidate's block median below the baseline's in {wins} of {len(blocks[0])} blocks;"
          f" host steal {steal_text(steal)}")


def main():
    if sys.argv[1:] == ["--worker"]:
        worker_main()
        return
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("baseline", type=pathlib.Path, help="the atcsim-server to compare against")
    parser.add_argument("candidate", type=pathlib.Path, help="the atcsim-server under test")
    parser.add_argument("--baseline-client", type=pathlib.Path, default=CLIENT,
                        help="the client_py directory that speaks the baseline's protocol")
    parser.add_argument("--candidate-client", type=pathlib.Path, default=CLIENT,
                        help="the client_py directory that speaks the candidate's protocol")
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
    for path in (args.baseline_client, args.candidate_client):
        if not (path / "atcsim" / "__init__.py").is_file():
            parser.error(f"{path}: not a client_py directory (no atcsim/__init__.py)")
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
    binaries = (args.baseline, args.candidate)
    clients = (args.baseline_client, args.candidate_client)
    if args.round_trip:
        samples, steal = compare_round_trips(binaries, clients, args.iterations)
        print_round_trips(("baseline", "candidate"), samples, steal, args.iterations)
        return

    from client_bench import steal_text

    cells, steal = compare(binaries, clients, args.envs, threads, args.rounds, args.seconds,
                           not args.socket)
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
