"""Where a batched request's CPU goes, thread by thread, with user and system time apart.

Two requests in flight over tcp loopback, as in bench/client_bench.py, with the replies on the
socket and in shared memory, interleaved; beside them the pool's in-process step of the same batch
(atcsim-bench-core, same run). The client bench's CPU table shows the server's loop taking about
100 us more per 64-env request than the in-process step. This table says which of two causes it
is: system calls (sys), or the same user-space work running slower on cores it shares with the
client and the I/O threads (user). ``--pinned`` runs the server on CPU 0 (``--cpus 0``) and this
client on CPU 1, so that each keeps a core and its caches to itself.

Usage: .venv/bin/python bench/cpu_split.py [--envs 64] [--seconds 2] [--rounds 3] [--threads 1]
                                          [--pinned]
"""

import argparse
import os

from atcsim import LocalServer
from client_bench import (BUILD, CpuClock, StealClock, core_speed, pin_this_process,
                          shared_against_socket)

TRANSPORTS = ("socket", "shared memory")  # in the order shared_against_socket measures them


def measure(server, envs, seconds, rounds):
    """For each transport: the median agent-steps/s over ``rounds`` cells and the mean
    microseconds of CPU per request of each group, user and system apart (None without /proc)."""
    cells = shared_against_socket({"server": server}, seconds, rounds, (envs,), cpu_split=True)
    return dict(zip(TRANSPORTS, cells[(envs, "server")]))


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, default=64, help="envs per request")
    parser.add_argument("--seconds", type=float, default=2.0, help="per cell")
    parser.add_argument("--rounds", type=int, default=3, help="cells per transport")
    parser.add_argument("--threads", type=int, default=1, help="server worker threads")
    parser.add_argument("--pinned", action="store_true",
                        help="server on CPU 0 (--cpus 0), this client on CPU 1")
    args = parser.parse_args()
    if args.pinned and not {0, 1} <= os.sched_getaffinity(0):
        parser.error("--pinned needs CPUs 0 and 1")

    _, pool_us, _ = core_speed(0.3, (args.envs,))
    server = LocalServer(bind="tcp://127.0.0.1:0", threads=args.threads,
                         binary=str(BUILD / "atcsim-server"), cpus=[0] if args.pinned else None)
    before = pin_this_process({1}) if args.pinned else None
    steal = StealClock()
    try:
        figures = measure(server, args.envs, args.seconds, args.rounds)
    finally:
        if before is not None:
            pin_this_process(before)
        server.stop()
    where = "server --cpus 0, client on CPU 1" if args.pinned else "unpinned"
    print(f"CPU per request, {args.envs} envs per request, two in flight, tcp loopback, server "
          f"--threads {args.threads}, {where}, mean of {args.rounds} cells per transport, "
          f"interleaved (us; utime and stime from /proc):")
    print(f"  {'thread':<10}" + "".join(f"{label:>22}" for label in TRANSPORTS))
    print(f"  {'':<10}" + f"{'user':>13}{'sys':>9}" * len(TRANSPORTS))
    if any(cpu is None for _, cpu in figures.values()):
        print("  (no /proc here: no CPU figures)")
    else:
        for group in CpuClock.GROUPS + ("total",):
            row = f"  {group:<10}"
            for label in TRANSPORTS:
                cpu = figures[label][1]
                pick = CpuClock.GROUPS if group == "total" else (group,)
                user = sum(cpu[f"{g} user"] for g in pick)
                system = sum(cpu[f"{g} sys"] for g in pick)
                row += f"{user:13.1f}{system:9.1f}"
            print(row)
    print(f"  {'agent-steps/s':<10}" +
          "".join(f"{figures[label][0] / 1e6:21.2f}M" for label in TRANSPORTS))
    step = pool_us[args.envs]
    print(f"  the pool's in-process step of {args.envs} envs on one thread "
          f"(atcsim-bench-core --pool-envs {args.envs}): {step:.1f} us")
    if all(cpu is not None for _, cpu in figures.values()):
        print("  the server loop's user time less that step: " + ", ".join(
            f"{figures[label][1]['server user'] - step:.1f} us ({label})"
            for label in TRANSPORTS))
    print(f"  host steal during the cells: {steal.text()} of the CPU time wanted (/proc/stat)")


if __name__ == "__main__":
    main()
