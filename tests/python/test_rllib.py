"""atcsim.rllib against real servers: the env creator spreads env runners over the servers it is
given, RLlib's PPO and SAC train with one shared policy and two env runners, and on Ray's
multi-node test cluster each node's runner uses its node's server."""

import numpy as np
import pytest
import ray
from ray.rllib.env.env_context import EnvContext

from atcsim import Connection, rllib
from atcsim._proto import pb

CONFIG = {"env": "SA", "num_aircraft": 5, "num_neighbours": 2}


def env_steps(endpoint: str) -> int:
    connection = Connection(endpoint, timeout_s=10)
    try:
        return connection.call("stats", pb.StatsRequest()).env_steps
    finally:
        connection.close()


def test_rllib_on_a_cluster_steps_each_node_s_own_server():
    # First in the file: it connects to its own cluster, before the module's local Ray starts.
    from ray.cluster_utils import Cluster

    from atcsim.node_server import node_server_endpoints, stop_node_servers
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        ray.init(address=cluster.address, include_dashboard=False, log_to_driver=False)
        config = rllib.ppo_config({**CONFIG, "server": "node"}).training(
            train_batch_size=400, minibatch_size=100, num_epochs=1)
        algo = config.build_algo()
        try:
            for _ in range(2):
                result = algo.train()
            steps = [env_steps(e) for e in node_server_endpoints().values()]
        finally:
            algo.stop()
            stop_node_servers()
        assert "policy_loss" in result["learners"][rllib.POLICY]
        assert len(steps) == 2 and min(steps) > 0  # a server on each node, each stepped
    finally:
        ray.shutdown()
        cluster.shutdown()
    with pytest.raises(ValueError, match="server must be 'node' or 'private'"):
        rllib.env_creator(EnvContext({**CONFIG, "server": "nodes"}, worker_index=1))


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_the_creator_spreads_runners_over_the_endpoints(server_factory):
    a, b = server_factory(), server_factory()
    config = {**CONFIG, "endpoints": [a.endpoint, b.endpoint], "seed": 3}
    envs = [rllib.env_creator(EnvContext(config, worker_index=w)) for w in (1, 2, 3)]
    observations = []
    for env in envs:
        obs, _ = env.reset()
        observations.append(np.concatenate(list(obs.values())))
    assert [e.par_env._connection.endpoint for e in envs] == [a.endpoint, b.endpoint, a.endpoint]
    # Each runner plays its own seeds, not its neighbour's.
    assert not np.array_equal(observations[0], observations[1])
    assert not np.array_equal(observations[0], observations[2])
    for env in envs:
        env.close()


@pytest.mark.parametrize("algorithm", ["ppo", "sac"])
def test_rllib_trains_against_two_servers(server_factory, local_ray, algorithm):
    a, b = server_factory(), server_factory()
    env_config = {**CONFIG, "endpoints": [a.endpoint, b.endpoint]}
    if algorithm == "ppo":
        config = rllib.ppo_config(env_config).training(train_batch_size=400, minibatch_size=100,
                                                       num_epochs=1)
        loss = "policy_loss"
    else:
        config = rllib.sac_config(env_config).training(
            num_steps_sampled_before_learning_starts=200, train_batch_size=64)
        loss = "qf_loss"
    algo = config.build_algo()
    try:
        for _ in range(2):
            result = algo.train()
    finally:
        algo.stop()
    assert loss in result["learners"][rllib.POLICY]
    assert env_steps(a.endpoint) > 0 and env_steps(b.endpoint) > 0  # both servers stepped
