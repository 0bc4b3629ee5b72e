"""The experiment grid on Ray Tune (``python -m atcsim.experiments --ray [ADDRESS]``).

Each run of the grid is one Tune trial of the project's learner (atcsim.learn.trainer), with its
own private server on the node Ray places it on (or its node's shared server, or one of the
servers given, shared out in grid order): every validation is reported to Tune, and every
checkpoint (the whole run directory: networks, optimiser, replay buffer, logs, best models) goes
through Tune's storage. A grid stopped halfway is resumed by running the same command again: the
finished trials stay, the others continue from their last checkpoint. At the end each run's
directory is copied to OUT/NAME and the results table is written; a run already in OUT/NAME
with its evaluation is not trained again.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
from dataclasses import asdict
from typing import Dict, List, Optional

import ray
from ray import tune

from atcsim.experiments import Run, evaluate_run, train_args
from atcsim.node_server import node_server_endpoint, stop_node_servers

# Tune's experiment directory inside OUT.
EXPERIMENT = "tune"
# What a trial holds on its node: one learner thread and its private server's thread.
TRIAL_RESOURCES = {"cpu": 1}


def _trial(config: Dict) -> None:
    """One run of the grid as a Tune function trainable."""
    from atcsim.learn.trainer import Trainer
    from atcsim.train import build_parser, config_from_args

    run = Run(**config["run"])
    run_dir = os.path.join(tune.get_context().get_trial_dir(), run.name)
    checkpoint = tune.get_checkpoint()
    episodes = 0
    # What a stopped start left past its last checkpoint (or all of it, before its first one)
    # goes: the run starts again from the checkpoint, or from nothing. The log of starts stays.
    if os.path.isdir(run_dir):
        for entry in os.listdir(run_dir):
            path = os.path.join(run_dir, entry)
            if entry != "starts.jsonl":
                shutil.rmtree(path) if os.path.isdir(path) else os.remove(path)
    if checkpoint is not None:  # resumed: the run directory as it was at its last checkpoint
        with checkpoint.as_directory() as saved:
            # The log of starts: this directory's where it has one (it has every start),
            # else the checkpoint's (a restored trial may get a new directory).
            keep = os.path.exists(os.path.join(run_dir, "starts.jsonl"))
            shutil.copytree(saved, run_dir, dirs_exist_ok=True,
                            ignore=shutil.ignore_patterns("starts.jsonl") if keep else None)
        with open(os.path.join(run_dir, "train.csv")) as f:
            episodes = sum(1 for _ in f) - 1
    if os.path.exists(os.path.join(run_dir, "eval.json")):
        return  # finished before the grid stopped
    os.makedirs(run_dir, exist_ok=True)
    endpoint = None  # a private server, started and stopped by the Trainer
    if config.get("endpoints"):
        endpoints = config["endpoints"]
        endpoint = endpoints[config["order"].index(run.name) % len(endpoints)]
    elif config.get("server") == "node":
        endpoint = node_server_endpoint(threads=2)
    with open(os.path.join(run_dir, "starts.jsonl"), "a") as f:  # where and from what episode
        f.write(json.dumps({"node": ray.get_runtime_context().get_node_id(),
                            "server": endpoint or "private", "from_episode": episodes}) + "\n")
    last: Dict = {}

    def report(event: str, row: Dict) -> None:
        if event == "validation":
            last.update({f"validation_{k}": v for k, v in row.items()})
            tune.report(dict(last))
        else:
            tune.report({**last, "checkpoint_episode": row["episode"]},
                        checkpoint=tune.Checkpoint.from_directory(run_dir))

    args = build_parser().parse_args(train_args(run, config["profile"], run_dir,
                                                config["extra"]))
    trainer = Trainer(config_from_args(args), run_dir, endpoint=endpoint, resume=True,
                      progress=False, on_event=report)
    try:
        trainer.run()
    finally:
        trainer.close()
    table = evaluate_run(run, run_dir, config["profile"], endpoint=endpoint)
    test = {f"test_intrusions_M{row['num_aircraft']}": row["model"]["intrusions"]
            for row in table}
    tune.report({**last, **test, "evaluated": 1},
                checkpoint=tune.Checkpoint.from_directory(run_dir))


def _check_reachable(address: Optional[str], timeout_s: float = 10.0) -> None:
    """Stops with one message if a host:port address does not accept a connection: ray.init
    itself would retry for minutes."""
    if address is None or address == "auto":
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise SystemExit(f"--ray {address}: expected host:port (e.g. 10.0.0.1:6379) or auto")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as e:
        raise SystemExit(f"cannot reach the Ray cluster at {address}: {e}") from None


def _check_servers(endpoints: List[str], timeout_s: float = 10.0) -> None:
    """Stops with one message naming the first server that does not answer a hello."""
    from atcsim._proto import pb
    from atcsim.connection import Connection
    from atcsim.errors import AtcsimError
    for endpoint in endpoints:
        try:
            conn = Connection(endpoint, timeout_s=timeout_s)
        except (AtcsimError, ValueError) as e:
            raise SystemExit(f"server {endpoint}: {e}") from None
        try:
            conn.call("hello", pb.HelloRequest(client_name="atcsim.experiments"))
        except AtcsimError as e:
            raise SystemExit(f"server {endpoint} does not answer: {e}") from None
        finally:
            conn.close()


def _check_out_dir(out_dir: str, names: List[str]) -> bool:
    """Refuses, before anything is written, a grid directory that is a file, or that holds
    files but no grid (neither a Tune experiment nor a run of this grid). Returns whether it
    holds a Tune experiment to resume."""
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise SystemExit(f"--out {out_dir} is a file, not a grid directory")
    if not os.path.isdir(out_dir) or not os.listdir(out_dir):
        return False
    path = os.path.join(out_dir, EXPERIMENT)
    if os.path.exists(path):
        if not tune.Tuner.can_restore(path):
            raise SystemExit(f"{path} is not a Tune experiment that can be resumed; give a new "
                             "directory")
        return True
    if not any(os.path.isdir(os.path.join(out_dir, n)) for n in names):
        raise SystemExit(f"{out_dir} holds no grid to resume (no {EXPERIMENT}/ and no run of "
                         "this grid); give a new or empty directory, or an earlier grid's --out")
    return False


def run_grid_on_ray(runs: List[Run], profile: Dict, out_dir: str, address: Optional[str],
                    extra: List[str], server: str = "private", endpoints: List[str] = (),
                    cpus: Optional[int] = None, log=print) -> None:
    """Runs (or resumes) the grid as Tune trials; copies each finished run to out_dir/NAME.
    ``cpus`` caps a local Ray's CPUs, and so the trials at once."""
    out_dir = os.path.abspath(out_dir)
    resuming = _check_out_dir(out_dir, [r.name for r in runs])
    _check_servers(list(endpoints))
    runs = [r for r in runs if not os.path.exists(os.path.join(out_dir, r.name, "eval.json"))]
    path = os.path.join(out_dir, EXPERIMENT)
    if not runs and not resuming:
        return  # every run is finished
    os.makedirs(out_dir, exist_ok=True)
    if not ray.is_initialized():
        _check_reachable(address)
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False,
                     **({"num_cpus": cpus} if cpus else {}))
        except (ConnectionError, ValueError, RuntimeError) as e:
            raise SystemExit(f"cannot reach the Ray cluster at {address}: {e}") from None
    trainable = tune.with_resources(_trial, TRIAL_RESOURCES)
    if resuming:
        log(f"resuming the grid in {path}")
        tuner = tune.Tuner.restore(path, trainable, resume_unfinished=True, resume_errored=True)
    else:
        space = {"run": tune.grid_search([asdict(r) for r in runs]), "profile": profile,
                 "extra": extra, "server": server, "endpoints": list(endpoints),
                 "order": [r.name for r in runs]}
        tuner = tune.Tuner(trainable, param_space=space, run_config=tune.RunConfig(
            name=EXPERIMENT, storage_path=out_dir, verbose=0,
            checkpoint_config=tune.CheckpointConfig(num_to_keep=1)))
    try:
        results = tuner.fit()
    finally:
        stop_node_servers()
    for result in results:
        if result.error is not None:
            log(f"a trial failed: {result.error}")
            continue
        if result.checkpoint is None:
            continue
        with result.checkpoint.as_directory() as saved:
            name = Run(**result.config["run"]).name
            if os.path.exists(os.path.join(saved, "eval.json")):
                shutil.copytree(saved, os.path.join(out_dir, name), dirs_exist_ok=True)
                log(f"{name}: done")
