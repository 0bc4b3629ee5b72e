"""atcsim: PettingZoo- and batched environments over the atcsim server.

    import atcsim
    env = atcsim.parallel_env({"env": "SA", "num_aircraft": 15, "num_neighbours": 4})
    obs, infos = env.reset(seed=1)

With no ``endpoint`` a private server process is started on a local socket and stopped on
close; pass ``endpoint="tcp://host:port"`` to use a running ``atcsim-server``.
"""

from atcsim.connection import Connection
from atcsim.curve import CurveKeys
from atcsim.errors import AtcsimError, AtcsimTimeout
from atcsim.gymnasium_vector_env import AtcsimGymnasiumVectorEnv
from atcsim.local_server import LocalServer
from atcsim.parallel_env import AtcsimParallelEnv
from atcsim.remote_pool import Batch, RemotePool
from atcsim.spec import EnvSpec
from atcsim.vector_env import AtcsimVectorEnv

__version__ = "0.2.0"


def parallel_env(config, endpoint=None, **kwargs) -> AtcsimParallelEnv:
    """A PettingZoo ParallelEnv; ``config`` is an env name or a dict (see spec.config_to_proto)."""
    return AtcsimParallelEnv(config, endpoint=endpoint, **kwargs)


def vector_env(config, num_envs, endpoint=None, **kwargs) -> AtcsimVectorEnv:
    """``num_envs`` envs stepped as one batch, arrays shaped [envs, agents, ...]."""
    return AtcsimVectorEnv(config, num_envs, endpoint=endpoint, **kwargs)


def gymnasium_vector_env(config, num_envs, endpoint=None,
                         **kwargs) -> AtcsimGymnasiumVectorEnv:
    """``num_envs`` scenarios as a ``gymnasium.vector.VectorEnv``: joint observations and
    actions, one reward and one pair of flags per scenario (per-agent arrays in ``info``)."""
    return AtcsimGymnasiumVectorEnv(config, num_envs, endpoint=endpoint, **kwargs)


__all__ = ["AtcsimError", "AtcsimGymnasiumVectorEnv", "AtcsimTimeout", "AtcsimParallelEnv",
           "AtcsimVectorEnv", "Batch", "Connection", "CurveKeys", "EnvSpec", "LocalServer",
           "RemotePool", "gymnasium_vector_env", "parallel_env", "vector_env"]
