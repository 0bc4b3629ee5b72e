"""One atcsim server per Ray node, shared by the Tune trials (``--ray-server node``) or RLlib env
runners (``env_config["server"] = "node"``) that run there: a detached Ray actor pinned to its
node and named after it, so the first process on the node that asks starts it and the others
find it."""

from __future__ import annotations

from typing import Dict

import ray

_NAMESPACE = "atcsim"
_PREFIX = "atcsim-server-"


@ray.remote(num_cpus=0)
class NodeServer:
    """The node's atcsim-server, on a local socket: its clients are on the same machine, and so
    can also use shared memory."""

    def __init__(self, threads: int):
        import atcsim
        self.server = atcsim.LocalServer(threads=threads)

    def endpoint(self) -> str:
        return self.server.endpoint


def node_server_endpoint(threads: int = 2) -> str:
    """The endpoint of this node's server, started by the first caller on the node."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy
    node = ray.get_runtime_context().get_node_id()
    # Detached: it outlives the trial or runner that started it; stop_node_servers ends it.
    actor = NodeServer.options(
        name=f"{_PREFIX}{node}", namespace=_NAMESPACE, get_if_exists=True, lifetime="detached",
        scheduling_strategy=NodeAffinitySchedulingStrategy(node, soft=False)).remote(threads)
    return ray.get(actor.endpoint.remote())


def _node_servers():
    """(node id, actor handle) of every node server running in the cluster."""
    for entry in ray.util.list_named_actors(all_namespaces=True):
        if entry["namespace"] == _NAMESPACE and entry["name"].startswith(_PREFIX):
            yield (entry["name"].removeprefix(_PREFIX),
                   ray.get_actor(entry["name"], namespace=_NAMESPACE))


def node_server_endpoints() -> Dict[str, str]:
    """The node servers running in the cluster: node id -> endpoint."""
    return {node: ray.get(actor.endpoint.remote()) for node, actor in _node_servers()}


def stop_node_servers() -> None:
    """Stops every node server of the cluster (the driver, when its grid or training ends)."""
    for _, actor in _node_servers():
        ray.kill(actor)
