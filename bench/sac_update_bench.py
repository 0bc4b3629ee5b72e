"""Cost of one SAC update (batch 256, 3 x 256 ReLU, obs 36, action 2: SA with N = 4) with
whatever torch the running Python has, so torch builds can be compared on one machine:

    .venv/bin/python bench/sac_update_bench.py          # PyPI's wheel (the project's choice)
    /usr/bin/python3 bench/sac_update_bench.py          # Debian's python3-torch
"""

import importlib.util
import pathlib
import sys
import time

import numpy as np
import torch

# Load sac.py alone: the atcsim package needs pyzmq and friends, which a system Python may lack.
_path = pathlib.Path(__file__).resolve().parents[1] / "client_py" / "atcsim" / "learn" / "sac.py"
_spec = importlib.util.spec_from_file_location("atcsim_sac", _path)
sac_module = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = sac_module  # dataclasses look their module up
_spec.loader.exec_module(sac_module)


def main():
    rng = np.random.default_rng(0)
    batch = (rng.normal(size=(256, 36)).astype(np.float32),
             rng.uniform(-1, 1, (256, 2)).astype(np.float32),
             rng.normal(size=256).astype(np.float32),
             rng.normal(size=(256, 36)).astype(np.float32), np.zeros(256, np.float32))
    print(f"torch {torch.__version__} from {pathlib.Path(torch.__file__).parent}")
    print(f"BLAS/backend: {torch.__config__.show().splitlines()[0:1]}")
    for threads in (1, 2):
        torch.set_num_threads(threads)
        agent = sac_module.SAC(36, 2, sac_module.SACConfig(), seed=0)
        for _ in range(5):
            agent.update(*batch)
        n = 40
        t0 = time.perf_counter()
        for _ in range(n):
            agent.update(*batch)
        ms = (time.perf_counter() - t0) / n * 1000
        print(f"  threads={threads}: {ms:7.1f} ms per SAC update")


if __name__ == "__main__":
    main()
