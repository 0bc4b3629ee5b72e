"""A soak of one server: many client processes for minutes, mixing make, reset, step and close,
with clients killed mid-request, slow readers and clients that vanish without closing, while the
server's memory, open files and pools are sampled. Every episode a client finished is replayed
afterwards against a fresh server with the same config, seeds and actions (up to --replay of
them, at least one of every client's), and must give the same bits.

    .venv/bin/python bench/soak.py [--clients 64] [--seconds 600] [--kill-every 2]

Each client loops over short episodes: a vector env of 1-8 SA envs of 4-12 aircraft, a seeded
reset, 5-40 steps of seeded random actions, a digest of every observation and reward. Its mode
per episode is plain, slow (each reply read 50 ms after the request was sent) or vanish (the env
is dropped without a close, so the server reclaims its pool when idle). Every --kill-every
seconds one client is killed with SIGKILL wherever it is and a new one starts. Loopback only.
Printed: the server's RSS, open files, pools and envs over the run beside their values at the
start, the requests served, and the replay's mismatches (which must be 0).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import multiprocessing
import os
import pathlib
import random
import shutil
import sys
import tempfile
import time

CONFIG = {"env": "SA", "num_neighbours": 2}


def _episode_plan(rng):
    import numpy as np
    return {"num_aircraft": int(rng.integers(4, 13)), "num_envs": int(rng.integers(1, 9)),
            "seed": int(rng.integers(0, 1 << 30)), "steps": int(rng.integers(5, 41)),
            "mode": str(rng.choice(np.array(["plain", "slow", "vanish"])))}


def play(endpoint: str, plan: dict) -> str:
    """Plays one planned episode against endpoint; returns the digest of what it saw."""
    import numpy as np

    import atcsim
    venv = atcsim.vector_env({**CONFIG, "num_aircraft": plan["num_aircraft"]}, plan["num_envs"],
                             endpoint=endpoint, seed=plan["seed"], timeout_s=60.0,
                             shared_memory=False)
    digest = hashlib.sha256()
    obs, _ = venv.reset()
    digest.update(obs.tobytes())
    actions_rng = np.random.default_rng(plan["seed"])
    shape = venv.no_action().shape
    for _ in range(plan["steps"]):
        actions = actions_rng.uniform(-1, 1, shape).astype(np.float32)
        if plan["mode"] == "slow":
            handle = venv.step_async(actions)
            time.sleep(0.05)
            obs, reward, *_ = venv.step_wait(handle)
        else:
            obs, reward, *_ = venv.step(actions)
        digest.update(obs.tobytes())
        digest.update(reward.tobytes())
    if plan["mode"] == "vanish":
        venv._connection.close()  # gone without a close: the server reclaims the pool when idle
    else:
        venv.close()
    return digest.hexdigest()


def _client(endpoint: str, client_id: int, deadline: float, out_path: str) -> None:
    import numpy as np
    rng = np.random.default_rng(client_id)
    with open(out_path, "a") as out:
        while time.time() < deadline:
            plan = _episode_plan(rng)
            plan["digest"] = play(endpoint, plan)
            plan["client"] = client_id
            out.write(json.dumps(plan) + "\n")
            out.flush()


def _server_sample(pid: int, endpoint: str) -> dict:
    from atcsim import Connection
    from atcsim._proto import pb
    with open(f"/proc/{pid}/status") as f:
        rss_kib = next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))
    with Connection(endpoint, timeout_s=30) as c:
        stats = c.call("stats", pb.StatsRequest())
    return {"rss_mib": rss_kib / 1024, "open_files": len(os.listdir(f"/proc/{pid}/fd")),
            "pools": stats.pools, "envs": stats.envs, "requests": stats.requests,
            "pools_reclaimed": stats.pools_reclaimed}


def soak(clients: int, seconds: float, kill_every: float, idle_timeout_s: float = 5.0,
         replay: int = 3000, log=print) -> dict:
    """Runs the soak; returns the samples, counts and the replay's mismatches."""
    from atcsim import LocalServer
    server = LocalServer(bind="tcp://127.0.0.1:0", threads=2,
                         extra_args=["--idle-timeout-s", str(idle_timeout_s)])
    ctx = multiprocessing.get_context("spawn")
    here = str(pathlib.Path(__file__).resolve().parent)
    if here not in sys.path:  # the clients import this module by name, as a caller loaded it
        sys.path.insert(0, here)
    work = pathlib.Path(tempfile.mkdtemp(prefix="atcsim-soak-"))
    deadline = time.time() + seconds
    procs = {}
    next_id = 0
    killed = 0

    def start():
        nonlocal next_id
        p = ctx.Process(target=_client, args=(server.endpoint, next_id, deadline,
                                               str(work / f"{next_id}.jsonl")), daemon=True)
        p.start()
        procs[next_id] = p
        next_id += 1

    try:
        samples = [_server_sample(server.process.pid, server.endpoint)]
        for _ in range(clients):
            start()
        chooser = random.Random(0)
        last_kill = last_sample = time.time()
        while time.time() < deadline:
            time.sleep(0.2)
            if server.process.poll() is not None:
                raise RuntimeError(f"the server exited with {server.process.returncode}")
            now = time.time()
            if now - last_kill >= kill_every:
                live = [k for k, p in procs.items() if p.is_alive()]
                if live:
                    procs.pop(chooser.choice(live)).kill()
                    killed += 1
                    start()
                last_kill = now
            if now - last_sample >= max(1.0, seconds / 30):
                samples.append(_server_sample(server.process.pid, server.endpoint))
                log(_format(samples[-1], now - (deadline - seconds)))
                last_sample = now
        for p in procs.values():
            p.join(120)
            if p.is_alive():
                p.kill()
        time.sleep(2 * idle_timeout_s)  # vanished and killed clients' pools reclaimed
        samples.append(_server_sample(server.process.pid, server.endpoint))
        alive = server.process.poll() is None
    finally:
        server.stop()
    episodes = []
    for f in sorted(work.glob("*.jsonl")):
        for line in f.read_text().splitlines():
            try:
                episodes.append(json.loads(line))
            except json.JSONDecodeError:
                pass  # the last line of a client killed while it wrote
    shutil.rmtree(work, ignore_errors=True)
    checked = _replay_sample(episodes, replay)
    mismatches = 0
    with LocalServer(bind="tcp://127.0.0.1:0", threads=2) as fresh:
        for plan in checked:
            if play(fresh.endpoint, {**plan, "mode": "plain"}) != plan["digest"]:
                mismatches += 1
    return {"samples": samples, "clients_started": next_id, "clients_killed": killed,
            "episodes": len(episodes), "replayed": len(checked), "mismatches": mismatches,
            "server_alive": alive}


def _replay_sample(episodes: list, limit: int) -> list:
    """Every episode, or ``limit`` of them drawn at random with at least one of every client's:
    a replay takes about as long as the episode did, so all of ten minutes' would take longer
    than the soak."""
    if len(episodes) <= limit:
        return episodes
    rng = random.Random(1)
    first = {}
    for plan in episodes:
        first.setdefault(plan["client"], plan)
    rest = [p for p in episodes if first[p["client"]] is not p]
    return list(first.values()) + rng.sample(rest, max(0, limit - len(first)))


def _format(s: dict, t: float) -> str:
    return (f"{t:7.0f} s  RSS {s['rss_mib']:7.1f} MiB  open files {s['open_files']:5d}  "
            f"pools {s['pools']:4d}  envs {s['envs']:5d}  requests {s['requests']:9d}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--clients", type=int, default=64)
    p.add_argument("--seconds", type=float, default=600)
    p.add_argument("--kill-every", type=float, default=2.0)
    p.add_argument("--replay", type=int, default=3000,
                   help="episodes replayed at most (all if fewer; at least one of each client)")
    a = p.parse_args()
    r = soak(a.clients, a.seconds, a.kill_every, replay=a.replay)
    first, peak_rss, last = r["samples"][0], max(s["rss_mib"] for s in r["samples"]), \
        r["samples"][-1]
    print(f"start:  {_format(first, 0)}")
    print(f"end:    {_format(last, a.seconds)}  (after the idle pools' reclaim)")
    print(f"peak RSS {peak_rss:.1f} MiB, peak open files "
          f"{max(s['open_files'] for s in r['samples'])}, pools reclaimed "
          f"{last['pools_reclaimed']}")
    print(f"clients started {r['clients_started']}, killed {r['clients_killed']}; episodes "
          f"finished {r['episodes']}, replayed {r['replayed']}, with different bits: "
          f"{r['mismatches']}; server alive: {r['server_alive']}")
    return 0 if r["mismatches"] == 0 and r["server_alive"] else 1


if __name__ == "__main__":
    sys.exit(main())
