"""python -m atcsim.report: the main job. Starts a server on loopback, trains SA (M = 15, N = 4,
individual termination) for a wall-clock budget, evaluates its best model on test
scenarios of M = 10, 15 and 20 beside the MVP resolver and no action, and writes report.md with the
table, the training curves and a scenario picture.

    python -m atcsim.report --minutes 13 --scenarios 100 --out report
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time

import atcsim
from atcsim.evaluate import RESOLVERS, evaluate, format_table
from atcsim.learn.plots import record_scenario, scenario_picture, training_curves
from atcsim.learn.policy import Policy
from atcsim.learn.trainer import TrainConfig, Trainer
from atcsim.train import build_parser, config_from_args


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m atcsim.report", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--minutes", type=float, default=13.0, help="training budget")
    p.add_argument("--scenarios", type=int, default=100, help="test scenarios per M")
    p.add_argument("--out", default="report")
    p.add_argument("--train-args", default="",
                   help="extra atcsim.train arguments, e.g. '--num-envs 8 --update-every 8'")
    a = p.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    run_dir = os.path.join(a.out, "run")
    # The report trains afresh each time: the previous report's run goes, anything else stays.
    if os.path.exists(os.path.join(run_dir, "config.json")):
        shutil.rmtree(run_dir)
    train_args = build_parser().parse_args(
        ["--out", run_dir, "--env", "SA", "--aircraft", "15", "--neighbours", "4",
         "--termination", "individual", "--max-minutes", str(a.minutes), "--episodes", "1000000",
         *a.train_args.split()])
    config: TrainConfig = config_from_args(train_args)
    server = atcsim.LocalServer(bind="tcp://127.0.0.1:0", threads=1)
    try:
        t0 = time.time()
        trainer = Trainer(config, run_dir, endpoint=server.endpoint, progress=True)
        summary = trainer.run()
        best = summary["best"][0]["path"] if summary["best"] else os.path.join(run_dir,
                                                                               "final.pt")
        policy = Policy.load(best)
        env_config = policy.env_config_any_size()
        result = evaluate(env_config, policy, [10, 15, 20], a.scenarios, server.endpoint)
        for name in RESOLVERS:
            resolver = evaluate(env_config, name, [10, 15, 20], a.scenarios, server.endpoint,
                                baseline=False, policy_name=name)
            for line, resolver_line in zip(result["table"], resolver["table"]):
                line[name] = resolver_line[name]
        with open(os.path.join(a.out, "evaluation.json"), "w") as f:
            json.dump(result["table"], f, indent=1)
        training_curves({"SA M=15 N=4": run_dir}, os.path.join(a.out, "training_curves.png"))
        venv = atcsim.vector_env(dict(env_config, num_aircraft=15), 1, endpoint=server.endpoint,
                                 with_state=True)
        recordings = {"trained policy": record_scenario(venv, policy, "test", 0),
                      "no action": record_scenario(venv, None, "test", 0)}
        venv.close()
        scenario_picture(recordings, os.path.join(a.out, "scenario.png"))
        elapsed = time.time() - t0
    finally:
        server.stop()
    beats = all(line["model"]["intrusions"] < line["none"]["intrusions"]
                for line in result["table"])
    chosen = "the best of the validations"
    if config.selection_scenarios > 0:
        chosen = (f"of the models the validations kept, the best on {config.selection_scenarios} "
                  "train scenarios that training does not play")
    with open(os.path.join(a.out, "report.md"), "w") as f:
        f.write(f"""# atcsim report

Trained SA (M = 15, N = 4, individual termination) for {a.minutes} minutes of wall time
({summary['episodes']} episodes, {summary['env_steps']} env steps, {summary['updates']} SAC
updates at {summary['ms_per_update']:.1f} ms each, torch {summary['torch']} with
{summary['torch_threads']} threads; {100 * summary['share_stepping_envs']:.1f}% of the wall time
stepping environments, {100 * summary['share_updating']:.1f}% updating,
{100 * summary['share_cloning_and_warmup']:.1f}% cloning demonstrations and warming the critics
up). Evaluated the best model ({os.path.basename(best)}: {chosen}) on the first
{a.scenarios} `test` scenarios of each size, beside the two conflict resolvers the server runs
(MVP, the classical yardstick, and the geometric resolver) and the no-action baseline on the same
scenarios. Total time
{elapsed / 60:.1f} min.

{format_table(result)}

Fewer intrusions than no action at every size: **{'yes' if beats else 'no'}**.

![training curves](training_curves.png)

![test scenario 0, M = 15](scenario.png)

Training arguments: `{' '.join(a.train_args.split()) or '(paper defaults)'}`.
Run directory: `run/` (train.csv, validation.csv, best/, summary.json).
""")
    print(format_table(result))
    print(f"report written to {os.path.join(a.out, 'report.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
