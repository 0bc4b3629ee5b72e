"""The experiment grid's throughput as runs are added: Ray Tune trials (python -m
atcsim.experiments, a local Ray) each with its private server, beside the same trials sharing
one server per node (--ray-server node), in one run of this script, on the same machine and the
same short runs.

For each K in --trials, a grid of K runs (SA, individual termination, the first K (N, M) of the
grid) is trained for --episodes episodes each with a small network, in each mode in turn, and
evaluated on 2 test scenarios per size. Printed: wall time, trials per hour, and env steps per
second summed over the runs' training (from each run's summary.json, counting the wall time of
the whole grid, Ray's start and the evaluation included).

    .venv/bin/python bench/grid_bench.py [--trials 1,2,4] [--episodes 40]
"""

import argparse
import json
import pathlib
import subprocess
import sys
import tempfile
import time

from atcsim.experiments import grid

TRAIN = "--num-envs 4 --hidden 64 --layers 2 --validate-every 10 --validation-scenarios 4 " \
        "--torch-threads 1"


def one_grid(mode: str, names, episodes: int, out: pathlib.Path) -> dict:
    cmd = [sys.executable, "-m", "atcsim.experiments", "--profile", "tiny", "--out", str(out),
           "--only", ",".join(names), "--train-arg", f"{TRAIN} --episodes {episodes}"]
    cmd += ["--ray-server", "node" if mode == "ray, node server" else "private"]
    t0 = time.perf_counter()
    run = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if run.returncode != 0:
        raise SystemExit(f"{mode} grid failed:\n{run.stdout[-2000:]}\n{run.stderr[-2000:]}")
    steps = sum(json.loads((out / n / "summary.json").read_text())["env_steps"] for n in names)
    return {"wall_s": wall, "trials_per_hour": len(names) / wall * 3600,
            "env_steps_per_s": steps / wall}


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--trials", default="1,2,4")
    p.add_argument("--episodes", type=int, default=40)
    a = p.parse_args()
    runs = [r for r in grid() if r.env == "SA" and r.termination == "individual"]
    print(f"{'trials':>6} {'mode':>21} {'wall s':>8} {'trials/h':>9} {'env steps/s':>12}")
    for k in (int(x) for x in a.trials.split(",")):
        names = [r.name for r in runs[:k]]
        for mode in ("ray, private servers", "ray, node server"):
            with tempfile.TemporaryDirectory() as tmp:
                r = one_grid(mode, names, a.episodes, pathlib.Path(tmp))
            print(f"{k:>6} {mode:>21} {r['wall_s']:8.1f} {r['trials_per_hour']:9.1f} "
                  f"{r['env_steps_per_s']:12.0f}", flush=True)


if __name__ == "__main__":
    main()
