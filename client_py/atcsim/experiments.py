"""python -m atcsim.experiments: the paper's experiment grid (§2.3).

SA for both termination modes and every (N, M), N in {2, 4, 8, 12}, M in {10, 15, 20}, M > N
(22 runs), plus PA, PL5, PL20 and RE at N = 4, M = 15 with individual termination; then the
test evaluation of each run's best model (N = 12 models on M = 15 and 20 only), and one results
table. Learners run as separate processes, several at once, against one or more servers; a
rerun resumes where it stopped (finished runs are skipped, unfinished ones resume from their
checkpoint).

    python -m atcsim.experiments --profile short --out runs/grid --parallel 2
    python -m atcsim.experiments --profile paper --endpoints tcp://gpu1:5555,tcp://gpu2:5555
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import Dict, List, Optional

PROFILES = {
    # The paper: 30,000 episodes, 120,000 for PL20 (the same amount of simulated time).
    "paper": {"episodes": 30000, "pl20_episodes": 120000, "max_minutes": 0.0, "scenarios": 1000},
    # Fits a 2-core machine: a wall-clock budget per run, 100 test scenarios per M.
    "short": {"episodes": 100000, "pl20_episodes": 400000, "max_minutes": 5.0, "scenarios": 100},
    # A smoke run for tests.
    "tiny": {"episodes": 3, "pl20_episodes": 3, "max_minutes": 0.0, "scenarios": 2},
}


@dataclass(frozen=True)
class Run:
    env: str
    termination: str
    neighbours: int
    aircraft: int

    @property
    def name(self) -> str:
        return f"{self.env}_{self.termination}_N{self.neighbours}_M{self.aircraft}"

    @property
    def test_counts(self) -> List[int]:
        return [15, 20] if self.neighbours == 12 else [10, 15, 20]


def grid() -> List[Run]:
    runs = [Run("SA", t, n, m) for t in ("individual", "global") for n in (2, 4, 8, 12)
            for m in (10, 15, 20) if m > n]
    runs += [Run(env, "individual", 4, 15) for env in ("PA", "PL5", "PL20", "RE")]
    return runs


def train_args(run: Run, profile: Dict, out: str, extra: List[str]) -> List[str]:
    """atcsim.train's arguments for one run of the grid, resuming from ``out`` if it holds one."""
    episodes = profile["pl20_episodes"] if run.env == "PL20" else profile["episodes"]
    return ["--env", run.env, "--termination", run.termination, "--neighbours",
            str(run.neighbours), "--aircraft", str(run.aircraft), "--episodes", str(episodes),
            "--max-minutes", str(profile["max_minutes"]), "--out", out, "--resume",
            "--no-progress", *extra]


def _train_cmd(run: Run, profile: Dict, out: str, endpoint: str, extra: List[str]) -> List[str]:
    return [sys.executable, "-m", "atcsim.train", "--endpoint", endpoint,
            *train_args(run, profile, out, extra)]


def best_model(run_dir: str) -> str:
    """The best validated model of a run, or its final one."""
    index = os.path.join(run_dir, "best", "index.json")
    if os.path.exists(index):
        with open(index) as f:
            best = json.load(f)
        if best:
            return best[0]["path"]
    return os.path.join(run_dir, "final.pt")


def evaluate_run(run: Run, run_dir: str, profile: Dict, endpoint: Optional[str]) -> List[Dict]:
    """Evaluates a run's best model on its test sizes; writes and returns the table."""
    from atcsim.evaluate import evaluate
    from atcsim.learn.policy import Policy
    policy = Policy.load(best_model(run_dir))
    result = evaluate(policy.env_config_any_size(), policy, run.test_counts,
                      profile["scenarios"], endpoint, policy_name="model")
    with open(os.path.join(run_dir, "eval.json"), "w") as f:
        json.dump(result["table"], f, indent=1)
    return result["table"]


def run_grid(runs: List[Run], profile: Dict, out_dir: str, endpoints: List[str], parallel: int,
             extra: List[str], log=print) -> List[Dict]:
    """Trains and evaluates every run not finished yet; returns the results of all runs."""
    os.makedirs(out_dir, exist_ok=True)
    pending = [r for r in runs if not os.path.exists(os.path.join(out_dir, r.name, "eval.json"))]
    running: List = []
    k = 0
    while pending or running:
        while pending and len(running) < parallel:
            run = pending.pop(0)
            run_dir = os.path.join(out_dir, run.name)
            os.makedirs(run_dir, exist_ok=True)
            if os.path.exists(os.path.join(run_dir, "summary.json")) and \
                    os.path.exists(os.path.join(run_dir, "trained")):
                running.append((run, None, run_dir))
                continue
            endpoint = endpoints[k % len(endpoints)]
            k += 1
            logf = open(os.path.join(run_dir, "train.log"), "a")
            proc = subprocess.Popen(_train_cmd(run, profile, run_dir, endpoint, extra),
                                    stdout=logf, stderr=subprocess.STDOUT)
            log(f"[{time.strftime('%H:%M:%S')}] training {run.name} on {endpoint}")
            running.append((run, proc, run_dir))
        time.sleep(0.5)
        still = []
        for run, proc, run_dir in running:
            if proc is not None and proc.poll() is None:
                still.append((run, proc, run_dir))
                continue
            if proc is not None and proc.returncode != 0:
                log(f"{run.name}: training failed (exit {proc.returncode}), see "
                    f"{run_dir}/train.log")
                continue
            open(os.path.join(run_dir, "trained"), "w").close()
            evaluate_run(run, run_dir, profile, endpoints[0])
            log(f"[{time.strftime('%H:%M:%S')}] evaluated {run.name}")
        running = still
    return collect_results(runs, out_dir)


def collect_results(runs: List[Run], out_dir: str) -> List[Dict]:
    """The evaluation tables of the runs that have one in out_dir/NAME/eval.json."""
    results = []
    for run in runs:
        path = os.path.join(out_dir, run.name, "eval.json")
        if os.path.exists(path):
            with open(path) as f:
                results.append({"run": run.name, "env": run.env, "termination": run.termination,
                                "N": run.neighbours, "M": run.aircraft, "table": json.load(f)})
    return results


def results_table(results: List[Dict]) -> str:
    """One Markdown table: each run on each test size, beside the no-action baseline."""
    lines = ["| run | test M | intrusions | no-action intrusions | actions / aircraft | "
             "distance overhead |", "|---|---|---|---|---|---|"]
    for r in results:
        for line in r["table"]:
            s, b = line["model"], line["none"]
            lines.append(f"| {r['run']} | {line['num_aircraft']} | {s['intrusions']:.2f} ± "
                         f"{s['intrusions_std']:.2f} | {b['intrusions']:.2f} | "
                         f"{s['actions_per_aircraft']:.2f} | {s['distance_overhead']:.4f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m atcsim.experiments", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--profile", choices=sorted(PROFILES), default="short")
    p.add_argument("--out", default="runs/grid")
    p.add_argument("--parallel", type=int, default=2, help="learners at once")
    p.add_argument("--endpoints", default=None,
                   help="comma-separated servers; default: one private server")
    p.add_argument("--only", default=None, help="comma-separated run names or prefixes")
    p.add_argument("--max-minutes", type=float, default=None, help="override the profile")
    p.add_argument("--train-arg", action="append", default=[],
                   help="extra argument passed to atcsim.train (repeatable)")
    p.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="run the grid as Ray Tune trials, on a local Ray (no ADDRESS) or the "
                        "cluster at ADDRESS (host:port, or auto); needs the rllib extra")
    p.add_argument("--ray-server", choices=["private", "node"], default="private",
                   help="with --ray: a private server per trial, or one per node shared by its "
                        "trials (a Ray actor)")
    a = p.parse_args(argv)
    profile = dict(PROFILES[a.profile])
    if a.max_minutes is not None:
        profile["max_minutes"] = a.max_minutes
    runs = grid()
    if a.only:
        keys = a.only.split(",")
        runs = [r for r in runs if any(r.name.startswith(k) for k in keys)]
    extra = [x for arg in a.train_arg for x in arg.split()]
    if a.ray is not None:
        from atcsim.tune_grid import run_grid_on_ray
        run_grid_on_ray(runs, profile, a.out, None if a.ray == "local" else a.ray, extra,
                        server=a.ray_server)
        return _write_table(collect_results(runs, a.out), a.out, a.profile)
    server: Optional[object] = None
    if a.endpoints:
        endpoints = a.endpoints.split(",")
    else:
        import atcsim
        server = atcsim.LocalServer(bind="tcp://127.0.0.1:0", threads=1)
        endpoints = [server.endpoint]
    try:
        results = run_grid(runs, profile, a.out, endpoints, a.parallel, extra)
    finally:
        if server is not None:
            server.stop()
    return _write_table(results, a.out, a.profile)


def _write_table(results: List[Dict], out_dir: str, profile: str) -> int:
    table = results_table(results)
    with open(os.path.join(out_dir, "results.md"), "w") as f:
        f.write(f"# Experiment grid, profile {profile}\n\n{table}\n")
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
