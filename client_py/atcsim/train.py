"""python -m atcsim.train: train a policy (paper Algorithm 1).

    python -m atcsim.train --env SA --aircraft 15 --neighbours 4 --episodes 30000 --out runs/sa
"""

from __future__ import annotations

import argparse
import json
import sys

from atcsim.learn.sac import SACConfig
from atcsim.learn.trainer import TrainConfig, Trainer


def parse_params(items):
    params = {}
    for item in items or []:
        name, _, value = item.partition("=")
        if not _:
            raise SystemExit(f"--param expects NAME=VALUE, got {item!r}")
        params[name] = float(value)
    return params


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m atcsim.train", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    d, s = TrainConfig(), SACConfig()
    p.add_argument("--env", default=d.env, choices=["SA", "PA", "PL5", "PL20", "RE"])
    p.add_argument("--aircraft", type=int, default=d.num_aircraft, help="M")
    p.add_argument("--neighbours", type=int, default=d.num_neighbours, help="N")
    p.add_argument("--termination", default=d.termination, choices=["individual", "global"])
    p.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="env config override, e.g. reward.drift=-0.1 (repeatable)")
    p.add_argument("--episodes", type=int, default=d.episodes)
    p.add_argument("--max-minutes", type=float, default=d.max_minutes,
                   help="stop after this much wall time (0: no limit)")
    p.add_argument("--num-envs", type=int, default=d.num_envs)
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--validate-every", type=int, default=d.validate_every)
    p.add_argument("--validation-scenarios", type=int, default=d.validation_scenarios)
    p.add_argument("--keep-best", type=int, default=d.keep_best)
    p.add_argument("--selection-scenarios", type=int, default=d.selection_scenarios,
                   help="at the end, rank the kept models again on this many unplayed train "
                        "scenarios (0: by validation alone)")
    p.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every)
    p.add_argument("--no-checkpoint-replay", action="store_true")
    p.add_argument("--torch-threads", type=int, default=d.torch_threads)
    for name in ("hidden", "layers", "batch_size", "buffer_size", "random_steps", "update_every",
                 "n_step"):
        p.add_argument("--" + name.replace("_", "-"), type=int, default=getattr(s, name))
    p.add_argument("--demo-policy", default=d.demo_policy,
                   help="server-side policy that plays the first --demo-episodes, e.g. mvp")
    p.add_argument("--demo-episodes", type=int, default=d.demo_episodes)
    p.add_argument("--demo-labels", action="store_true",
                   help="label the learner's own transitions with --demo-policy's actions at "
                        "the same states, for the cloning term (DAgger's queries)")
    p.add_argument("--bc-updates", type=int, default=d.bc_updates,
                   help="cloning steps of the actor on the demonstrations")
    p.add_argument("--critic-warmup-updates", type=int, default=d.critic_warmup_updates,
                   help="updates of the critics alone after cloning")
    for name in ("lr", "gamma", "tau", "init_alpha", "target_entropy_scale", "bc_weight"):
        p.add_argument("--" + name.replace("_", "-"), type=float, default=getattr(s, name))
    p.add_argument("--bf16-hidden", action="store_true",
                   help="the updates' hidden-to-hidden multiplies in bfloat16 (float32 weights)")
    p.add_argument("--endpoint", default=None, help="server; default: a private one")
    p.add_argument("--out", required=True, help="run directory")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    p.add_argument("--no-progress", action="store_true")
    return p


def config_from_args(a) -> TrainConfig:
    sac = SACConfig(hidden=a.hidden, layers=a.layers, lr=a.lr, gamma=a.gamma, tau=a.tau,
                    batch_size=a.batch_size, buffer_size=a.buffer_size,
                    random_steps=a.random_steps, update_every=a.update_every,
                    init_alpha=a.init_alpha, target_entropy_scale=a.target_entropy_scale,
                    bc_weight=a.bc_weight, n_step=a.n_step, bf16_hidden=a.bf16_hidden)
    return TrainConfig(env=a.env, num_aircraft=a.aircraft, num_neighbours=a.neighbours,
                       termination=a.termination, params=parse_params(a.param),
                       episodes=a.episodes, max_minutes=a.max_minutes, num_envs=a.num_envs,
                       seed=a.seed, validate_every=a.validate_every,
                       validation_scenarios=a.validation_scenarios, keep_best=a.keep_best,
                       selection_scenarios=a.selection_scenarios,
                       checkpoint_every=a.checkpoint_every,
                       checkpoint_replay=not a.no_checkpoint_replay,
                       torch_threads=a.torch_threads, demo_policy=a.demo_policy,
                       demo_episodes=a.demo_episodes, demo_labels=a.demo_labels,
                       bc_updates=a.bc_updates,
                       critic_warmup_updates=a.critic_warmup_updates, sac=sac)


def main(argv=None) -> int:
    a = build_parser().parse_args(argv)
    try:
        trainer = Trainer(config_from_args(a), a.out, endpoint=a.endpoint, resume=a.resume,
                          progress=not a.no_progress)
    except ValueError as e:  # a run directory that cannot take this run; nothing was written
        build_parser().error(str(e))
    try:
        summary = trainer.run()
    finally:
        trainer.close()
    print(json.dumps({k: v for k, v in summary.items() if k != "best"}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
