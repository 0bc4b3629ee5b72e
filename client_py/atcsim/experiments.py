"""python -m atcsim.experiments: the paper's experiment grid (§2.3).

SA for both termination modes and every (N, M), N in {2, 4, 8, 12}, M in {10, 15, 20}, M > N
(22 runs), plus PA, PL5, PL20 and RE at N = 4, M = 15 with individual termination; then the
test evaluation of each run's best model (N = 12 models on M = 15 and 20 only), and one results
table. Each run is a Ray Tune trial (atcsim.tune_grid) on a local Ray, or on the cluster at
--ray ADDRESS; each trial reaches a private server of its own, its node's server, or one of
--endpoints. A rerun resumes where it stopped (finished runs stay, unfinished ones resume from
their checkpoint).

    python -m atcsim.experiments --profile short --out runs/grid --parallel 2
    python -m atcsim.experiments --profile paper --ray auto --endpoints tcp://a:5555,tcp://b:5555
"""

from __future__ import annotations

import argparse
import json
import os
import sys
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
    p.add_argument("--parallel", type=int, default=None,
                   help="trials at once on a local Ray (the CPUs it declares; default: this "
                        "machine's); a cluster packs trials onto its own CPUs")
    p.add_argument("--endpoints", default=None,
                   help="comma-separated servers, shared out among the trials; default: each "
                        "trial's own private server (see --ray-server)")
    p.add_argument("--only", default=None, help="comma-separated run names or prefixes")
    p.add_argument("--max-minutes", type=float, default=None, help="override the profile")
    p.add_argument("--train-arg", action="append", default=[],
                   help="extra argument passed to atcsim.train (repeatable)")
    p.add_argument("--ray", nargs="?", const="local", default="local", metavar="ADDRESS",
                   help="the Ray cluster to run on (host:port, or auto for the one this "
                        "machine belongs to); default: a local Ray")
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
    address = None if a.ray == "local" else a.ray
    if address is not None and a.parallel is not None:
        p.error("--parallel sets a local Ray's CPUs; a cluster's trials use its own")
    endpoints = a.endpoints.split(",") if a.endpoints else []
    if endpoints and a.ray_server == "node":
        p.error("--ray-server node starts servers; --endpoints names servers: give one")
    try:
        from atcsim.tune_grid import run_grid_on_ray
    except ImportError as e:
        raise SystemExit(f"the grid runs on Ray Tune, which is missing ({e}); "
                         "pip install 'atcsim[grid]'") from None
    run_grid_on_ray(runs, profile, a.out, address, extra, server=a.ray_server,
                    endpoints=endpoints, cpus=a.parallel)
    return _write_table(collect_results(runs, a.out), a.out, a.profile)


def _write_table(results: List[Dict], out_dir: str, profile: str) -> int:
    table = results_table(results)
    with open(os.path.join(out_dir, "results.md"), "w") as f:
        f.write(f"# Experiment grid, profile {profile}\n\n{table}\n")
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
