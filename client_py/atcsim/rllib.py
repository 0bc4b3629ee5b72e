"""atcsim on RLlib: an env creator that spreads env runners over servers, and the documented
multi-agent PPO and SAC configs with one policy shared by all aircraft (extra ``rllib``).

    from atcsim import rllib
    config = rllib.ppo_config({"env": "SA", "num_aircraft": 15,
                               "endpoints": ["tcp://node1:5555", "tcp://node2:5555"]})
    algo = config.build_algo()
"""

from __future__ import annotations

from typing import Any, Mapping

from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.algorithms.sac import SACConfig
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.tune.registry import register_env

import atcsim

ENV_NAME = "atcsim"
POLICY = "shared"  # the one policy every aircraft uses

# Keys of env_config that say where the servers are and how to seed; the rest is the atcsim
# config (spec.config_to_proto).
_PLACEMENT_KEYS = ("endpoints", "endpoint", "server", "seed", "timeout_s")


def env_creator(env_config: Mapping[str, Any]) -> ParallelPettingZooEnv:
    """One env for an RLlib env runner, from ``env_config``: the atcsim config plus, optionally,
    ``endpoints`` (servers shared out by the runner's index, so runners spread over them),
    ``endpoint`` (one server), ``server="node"`` (the server of the runner's node, one per
    node, atcsim.node_server; the driver stops them with ``stop_node_servers()``), none of these
    (a private server for this env), ``seed`` (default 0; each runner and vector index gets its
    own seed sequence) and ``timeout_s``."""
    config = {k: v for k, v in dict(env_config).items() if k not in _PLACEMENT_KEYS}
    worker = getattr(env_config, "worker_index", 0)
    vector = getattr(env_config, "vector_index", 0)
    endpoint = env_config.get("endpoint")
    endpoints = env_config.get("endpoints")
    if endpoints:
        if isinstance(endpoints, str):
            endpoints = endpoints.split(",")
        endpoint = endpoints[(max(worker, 1) - 1) % len(endpoints)]
    elif env_config.get("server") == "node":
        from atcsim.node_server import node_server_endpoint
        endpoint = node_server_endpoint()
    elif env_config.get("server") not in (None, "private"):
        raise ValueError(f"env_config server must be 'node' or 'private', got "
                         f"{env_config.get('server')!r}")
    seed = int(env_config.get("seed", 0)) + 1_000_003 * worker + 7919 * vector
    env = atcsim.parallel_env(config, endpoint=endpoint, seed=seed,
                              timeout_s=float(env_config.get("timeout_s", 60.0)))
    return ParallelPettingZooEnv(env)


def register(name: str = ENV_NAME) -> str:
    """Registers ``env_creator`` with Ray under ``name``; returns the name."""
    register_env(name, env_creator)
    return name


def _shared(agent_id, episode, **kwargs) -> str:
    return POLICY


def ppo_config(env_config: Mapping[str, Any], num_env_runners: int = 2) -> PPOConfig:
    """PPO on RLlib's current API stack, one policy for all aircraft. Batch sizes are small, for
    a first run; raise ``train_batch_size`` (``.training(...)``) for real training."""
    return (PPOConfig()
            .environment(register(), env_config=dict(env_config))
            .env_runners(num_env_runners=num_env_runners)
            .multi_agent(policies={POLICY}, policy_mapping_fn=_shared)
            .training(train_batch_size=2000, minibatch_size=250, num_epochs=4))


def sac_config(env_config: Mapping[str, Any], num_env_runners: int = 2) -> SACConfig:
    """SAC on RLlib's current API stack, one policy for all aircraft, with the multi-agent
    episode replay buffer."""
    return (SACConfig()
            .environment(register(), env_config=dict(env_config))
            .env_runners(num_env_runners=num_env_runners, rollout_fragment_length=50)
            .multi_agent(policies={POLICY}, policy_mapping_fn=_shared)
            .training(replay_buffer_config={"type": "MultiAgentEpisodeReplayBuffer",
                                            "capacity": 1_000_000},
                      num_steps_sampled_before_learning_starts=1000, train_batch_size=256))
