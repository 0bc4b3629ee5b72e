"""The experiment grid on Ray Tune (``python -m atcsim.experiments --ray [ADDRESS]``).

Each run of the grid is one Tune trial of the project's learner (atcsim.learn.trainer), with its
own private server on the node Ray places it on: every validation is reported to Tune, and every
checkpoint (the whole run directory: networks, optimiser, replay buffer, logs, best models) goes
through Tune's storage. A grid stopped halfway is resumed by running the same command again: the
finished trials stay, the others continue from their last checkpoint. At the end each run's
directory is copied to OUT/NAME, as the process pool leaves it, and the same results table is
written.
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

# Tune's experiment directory inside OUT.
EXPERIMENT = "tune"
# What a trial holds on its node: one learner thread and its private server's thread.
TRIAL_RESOURCES = {"cpu": 1}


_NAMESPACE = "atcsim"
_NODE_SERVER_PREFIX = "atcsim-server-"


@ray.remote(num_cpus=0)
class NodeServer:
    """One atcsim-server for every trial on its node (``--ray-server node``), on a local socket:
    the trials are on the same machine, and so can also use shared memory."""

    def __init__(self, threads: int):
        import atcsim
        self.server = atcsim.LocalServer(threads=threads)

    def endpoint(self) -> str:
        return self.server.endpoint


def _node_server_endpoint(threads: int) -> str:
    """The endpoint of this node's server, started by the first trial on the node that asks."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy
    node = ray.get_runtime_context().get_node_id()
    # Detached: it outlives the trial that started it; the driver stops it when the grid ends.
    actor = NodeServer.options(
        name=f"{_NODE_SERVER_PREFIX}{node}", namespace=_NAMESPACE, get_if_exists=True,
        lifetime="detached",
        scheduling_strategy=NodeAffinitySchedulingStrategy(node, soft=False)).remote(threads)
    return ray.get(actor.endpoint.remote())


def _stop_node_servers() -> None:
    for entry in ray.util.list_named_actors(all_namespaces=True):
        if entry["namespace"] == _NAMESPACE and entry["name"].startswith(_NODE_SERVER_PREFIX):
            ray.kill(ray.get_actor(entry["name"], namespace=_NAMESPACE))


def _trial(config: Dict) -> None:
    """One run of the grid as a Tune function trainable."""
    from atcsim.learn.trainer import Trainer
    from atcsim.train import build_parser, config_from_args

    run = Run(**config["run"])
    run_dir = os.path.join(tune.get_context().get_trial_dir(), run.name)
    checkpoint = tune.get_checkpoint()
    episodes = 0
    if checkpoint is not None:  # resumed: the run directory as it was at its last checkpoint
        with checkpoint.as_directory() as saved:
            shutil.copytree(saved, run_dir, dirs_exist_ok=True)
        with open(os.path.join(run_dir, "train.csv")) as f:
            episodes = sum(1 for _ in f) - 1
    if os.path.exists(os.path.join(run_dir, "eval.json")):
        return  # finished before the grid stopped
    os.makedirs(run_dir, exist_ok=True)
    endpoint = None  # a private server, started and stopped by the Trainer
    if config.get("server") == "node":
        endpoint = _node_server_endpoint(threads=2)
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


def run_grid_on_ray(runs: List[Run], profile: Dict, out_dir: str, address: Optional[str],
                    extra: List[str], server: str = "private", log=print) -> None:
    """Runs (or resumes) the grid as Tune trials; copies each finished run to out_dir/NAME."""
    out_dir = os.path.abspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    if not ray.is_initialized():
        _check_reachable(address)
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        except (ConnectionError, ValueError, RuntimeError) as e:
            raise SystemExit(f"cannot reach the Ray cluster at {address}: {e}") from None
    path = os.path.join(out_dir, EXPERIMENT)
    trainable = tune.with_resources(_trial, TRIAL_RESOURCES)
    if tune.Tuner.can_restore(path):
        log(f"resuming the grid in {path}")
        tuner = tune.Tuner.restore(path, trainable, resume_unfinished=True, resume_errored=True)
    else:
        space = {"run": tune.grid_search([asdict(r) for r in runs]), "profile": profile,
                 "extra": extra, "server": server}
        tuner = tune.Tuner(trainable, param_space=space, run_config=tune.RunConfig(
            name=EXPERIMENT, storage_path=out_dir, verbose=0,
            checkpoint_config=tune.CheckpointConfig(num_to_keep=1)))
    try:
        results = tuner.fit()
    finally:
        _stop_node_servers()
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
