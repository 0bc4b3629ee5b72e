"""python -m atcsim.evaluate: a saved model (or --policy mvp, the Modified Voltage Potential
resolver the server runs, --policy geometric, its geometric resolver, or --policy none, the
no-action baseline) on the test scenario sets, batched through vector_env, beside the no-action
baseline.

    python -m atcsim.evaluate --model runs/sa/best/model_ep001230.pt --aircraft 10,15,20
    python -m atcsim.evaluate --policy mvp --env SA --scenarios 100
    python -m atcsim.evaluate --policy none --env SA --scenarios 100
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from typing import Dict, List, Optional, Sequence

import atcsim
from atcsim.learn.rollout import run_scenarios, summarize

CSV_COLUMNS = ["policy", "env", "num_aircraft", "scenario_index", "seed", "intrusions", "actions",
               "actions_per_aircraft", "distance_overhead", "steps", "aircraft_exited",
               "episode_return"]


def evaluate(env_config: Dict, policy, counts: Sequence[int], scenarios: int,
             endpoint: Optional[str], batch: int = 50, baseline: bool = True,
             policy_name: str = "model") -> Dict:
    """Runs ``policy`` (None: no action) and, if ``baseline``, the no-action baseline on the first
    ``scenarios`` test scenarios of each aircraft count. Returns {"rows": [...], "table": [...]}."""
    server = atcsim.LocalServer(threads=2) if endpoint is None else None
    endpoint = server.endpoint if server else endpoint
    rows: List[Dict] = []
    table: List[Dict] = []
    try:
        for m in counts:
            config = dict(env_config, num_aircraft=int(m))
            venv = atcsim.vector_env(config, min(batch, scenarios), endpoint=endpoint)
            try:
                if hasattr(policy, "check_env"):
                    policy.check_env(config["env"], venv.spec.obs_dim, venv.spec.action_dim)
                runs = [(policy_name, policy)] if policy is not None else []
                if baseline or policy is None:
                    runs.append(("none", None))
                line = {"num_aircraft": int(m), "scenarios": scenarios}
                for name, fn in runs:
                    episodes = run_scenarios(venv, fn, "test", range(scenarios))
                    s = summarize(episodes)
                    line[name] = s
                    for e in episodes:
                        rows.append({"policy": name, "env": env_config["env"], "num_aircraft": m,
                                     "scenario_index": e["scenario_index"], "seed": e["seed"],
                                     "intrusions": e["intrusions"], "actions": e["actions"],
                                     "actions_per_aircraft": e["actions"] / e["num_aircraft"],
                                     "distance_overhead": e["distance_overhead"],
                                     "steps": e["steps"], "aircraft_exited": e["aircraft_exited"],
                                     "episode_return": e["episode_return"]})
                table.append(line)
            finally:
                venv.close()
    finally:
        if server:
            server.stop()
    return {"rows": rows, "table": table}


# The conflict resolvers the server runs (its hello reply's policies), in table order.
RESOLVERS = ("mvp", "geometric")


def format_table(result: Dict, policy_name: str = "model") -> str:
    """A Markdown table of mean ± std per aircraft count: the policy, then the resolvers where
    the result has them, then the baseline."""
    out = ["| M | policy | intrusions | actions / aircraft | distance overhead | exited |",
           "|---|---|---|---|---|---|"]
    for line in result["table"]:
        for name in dict.fromkeys((policy_name, *RESOLVERS, "none")):
            if name not in line:
                continue
            s = line[name]
            label = "no action" if name == "none" else name
            out.append(f"| {line['num_aircraft']} | {label} | {s['intrusions']:.2f} ± "
                       f"{s['intrusions_std']:.2f} | {s['actions_per_aircraft']:.2f} ± "
                       f"{s['actions_per_aircraft_std']:.2f} | {s['distance_overhead']:.4f} ± "
                       f"{s['distance_overhead_std']:.4f} | {100 * s['exited']:.1f}% |")
    return "\n".join(out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m atcsim.evaluate", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", help="a saved model (.pt)")
    p.add_argument("--policy", choices=["model", *RESOLVERS, "none"], default="model",
                   help="mvp: the MVP conflict resolver, geometric: the smallest fixed turn that "
                        "clears the conflict, each beside no action; none: no action only")
    p.add_argument("--env", default=None, help="env (default: the model's, else SA)")
    p.add_argument("--neighbours", type=int, default=None)
    p.add_argument("--termination", default=None)
    p.add_argument("--aircraft", default="10,15,20", help="comma-separated M")
    p.add_argument("--scenarios", type=int, default=1000, help="test scenarios per M (<= 1000)")
    p.add_argument("--batch", type=int, default=50, help="envs per request")
    p.add_argument("--csv", help="per-scenario metrics")
    p.add_argument("--json", help="the summary table as JSON")
    p.add_argument("--endpoint", default=None, help="server; default: a private one")
    a = p.parse_args(argv)
    if not 1 <= a.scenarios <= 1000:
        p.error("--scenarios must be in [1, 1000]")
    policy, env_config = None, {"env": "SA"}
    if a.policy == "model":
        if not a.model:
            p.error("--model is required unless --policy none")
        from atcsim.learn.policy import Policy
        try:
            policy = Policy.load(a.model)
        except (OSError, ValueError) as e:
            p.error(f"--model: {e}")
        env_config = policy.env_config_any_size()
    elif a.model:
        p.error(f"--model goes with --policy model, not {a.policy}")
    elif a.policy in RESOLVERS:
        policy = a.policy
    for key, value in (("env", a.env), ("num_neighbours", a.neighbours),
                       ("termination", a.termination)):
        if value is not None:
            env_config[key] = value
    counts = [int(x) for x in a.aircraft.split(",")]
    name = a.policy if a.policy in RESOLVERS else "model"
    try:
        result = evaluate(env_config, policy, counts, a.scenarios, a.endpoint, a.batch,
                          policy_name=name)
    except ValueError as e:  # a model that cannot act in the env asked for
        p.error(f"--model: {e}")
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, CSV_COLUMNS)
            w.writeheader()
            w.writerows(result["rows"])
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result["table"], f, indent=1)
    print(f"test scenarios: {a.scenarios} per M, env {env_config}")
    print(format_table(result, name))
    return 0


if __name__ == "__main__":
    sys.exit(main())
