"""Algorithm 1 of the paper: multi-agent SAC over a vector env, with validation every 10th
episode, the 10 best models kept, CSV (and TensorBoard, where installed) logs, a progress bar,
checkpoints and resume."""

from __future__ import annotations

import csv
import json
import os
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Dict, List, Optional

import numpy as np
import torch

import atcsim
from atcsim.learn.normalizer import ObsNormalizer
from atcsim.learn.policy import Policy
from atcsim.learn.replay import NStepReturns, ReplayBuffer
from atcsim.learn.rollout import run_scenarios, summarize
from atcsim.learn.sac import SAC, SACConfig

TRAIN_COLUMNS = ["episode", "env_steps", "wall_s", "reward", "steps", "intrusions", "actions",
                 "actions_per_aircraft", "distance_overhead", "exited", "alpha"]
VALIDATION_COLUMNS = ["episode", "env_steps", "wall_s", "reward", "intrusions",
                      "actions_per_aircraft", "distance_overhead", "exited"]


@dataclass
class TrainConfig:
    env: str = "SA"
    num_aircraft: int = 15
    num_neighbours: int = 4
    termination: str = "individual"
    params: Dict[str, float] = field(default_factory=dict)  # env config overrides by name
    episodes: int = 30000
    max_minutes: float = 0.0          # wall-clock budget; 0 = none
    num_envs: int = 1                 # envs stepped together (the paper: 1)
    seed: int = 0
    validate_every: int = 10
    validation_scenarios: int = 20
    keep_best: int = 10
    # At the end, the kept models ranked again by their mean reward on this many train
    # scenarios that training does not play (the last indices of the set); 0: not ranked again.
    selection_scenarios: int = 0
    normalizer_episodes: int = 10
    checkpoint_every: int = 100       # episodes
    checkpoint_replay: bool = True    # include the replay buffer (resume is then exact)
    torch_threads: int = 0            # 0: torch's default
    # Demonstrations: the first demo_episodes episodes are played by a server-side policy (e.g.
    # "mvp") with no updates; their transitions enter the replay buffer marked (SACConfig.
    # bc_weight). Then bc_updates cloning steps of the actor (half of each batch from the
    # transitions where the demonstrator acts) and critic_warmup_updates of the critics alone.
    # With demo_labels the learner's own transitions are labelled too, with the demonstrator's
    # action at the same state (DAgger's queries), so the cloning term applies to them as well.
    demo_policy: str = ""
    demo_episodes: int = 0
    demo_labels: bool = False
    bc_updates: int = 0
    critic_warmup_updates: int = 0
    sac: SACConfig = field(default_factory=SACConfig)

    def env_config(self) -> Dict[str, Any]:
        return {"env": self.env, "num_aircraft": self.num_aircraft,
                "num_neighbours": self.num_neighbours, "termination": self.termination,
                **self.params}

    @staticmethod
    def from_dict(d: Dict[str, Any]) -> "TrainConfig":
        d = dict(d)
        sac = SACConfig(**d.pop("sac", {}))
        return TrainConfig(sac=sac, **d)


# What a run directory holds once training has started.
_RUN_FILES = ("config.json", "train.csv", "checkpoint.pt")
# Settings a resumed run may change: its budget, how it uses the machine, and the ranking of its
# models at the end.
_RESUMABLE_CHANGES = {"episodes", "max_minutes", "torch_threads", "checkpoint_every",
                      "selection_scenarios"}


def _flat(config: Dict[str, Any]) -> Dict[str, Any]:
    """A config dict with the SAC settings as "sac.NAME" entries."""
    out = {k: v for k, v in config.items() if k != "sac"}
    out.update({f"sac.{k}": v for k, v in config.get("sac", {}).items()})
    return out


def _check_run_dir(out_dir: str, config: TrainConfig, resume: bool) -> bool:
    """Whether to resume from out_dir; raises ValueError, before anything is written, for a
    directory that cannot take this run: a file, a run when not resuming, a run without a
    checkpoint, or a run with other settings."""
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise ValueError(f"run directory {out_dir} is a file")
    present = [f for f in _RUN_FILES if os.path.exists(os.path.join(out_dir, f))]
    if not resume:
        if present:
            raise ValueError(f"{out_dir} already holds a training run ({', '.join(present)}); "
                             "resume it (--resume) or choose another directory")
        return False
    if not present:
        return False  # nothing to resume yet: a new run
    if not os.path.exists(os.path.join(out_dir, "checkpoint.pt")) or \
            not os.path.exists(os.path.join(out_dir, "config.json")):
        raise ValueError(f"{out_dir} is not a run that can be resumed: it holds "
                         f"{', '.join(present)} but not both checkpoint.pt and config.json")
    with open(os.path.join(out_dir, "config.json")) as f:
        saved = _flat(json.load(f))
    given = _flat(asdict(config))
    # A setting added after the run was made takes its default, which keeps the earlier
    # behaviour, so older runs stay resumable.
    saved = {**_flat(asdict(TrainConfig())), **saved}
    changed = sorted(k for k in set(saved) | set(given)
                     if k not in _RESUMABLE_CHANGES and saved.get(k) != given.get(k))
    if changed:
        diffs = "; ".join(f"{k}: {saved.get(k)!r} in the run, {given.get(k)!r} given"
                          for k in changed)
        raise ValueError(f"{out_dir} was trained with other settings ({diffs})")
    return True


class _Logs:
    def __init__(self, out_dir: str, resume: bool):
        mode = "a" if resume else "w"
        self.train_f = open(os.path.join(out_dir, "train.csv"), mode, newline="")
        self.val_f = open(os.path.join(out_dir, "validation.csv"), mode, newline="")
        self.train = csv.DictWriter(self.train_f, TRAIN_COLUMNS)
        self.val = csv.DictWriter(self.val_f, VALIDATION_COLUMNS)
        if not resume:
            self.train.writeheader()
            self.val.writeheader()
        self.tb = None
        try:  # TensorBoard only where installed
            from torch.utils.tensorboard import SummaryWriter
            self.tb = SummaryWriter(os.path.join(out_dir, "tensorboard"))
        except Exception:
            pass

    def episode(self, row):
        self.train.writerow(row)
        self.train_f.flush()
        if self.tb:
            for k in ("reward", "intrusions", "actions"):
                self.tb.add_scalar(f"train/{k}", row[k], row["episode"])

    def validation(self, row):
        self.val.writerow(row)
        self.val_f.flush()
        if self.tb:
            for k in ("reward", "intrusions", "actions_per_aircraft"):
                self.tb.add_scalar(f"validation/{k}", row[k], row["episode"])

    def close(self):
        self.train_f.close()
        self.val_f.close()
        if self.tb:
            self.tb.close()


class Trainer:
    """Trains one policy; ``run()`` returns a summary with the measured costs. ``on_event``, if
    given, is called with ("validation", the validation row) after each validation and with
    ("checkpoint", {"episode": n}) after each checkpoint is written (a tuner reports them)."""

    def __init__(self, config: TrainConfig, out_dir: str, endpoint: Optional[str] = None,
                 resume: bool = False, progress: bool = True,
                 on_event: Optional[Callable[[str, Dict[str, Any]], None]] = None):
        for name in ("demo_episodes", "bc_updates", "critic_warmup_updates",
                     "selection_scenarios"):
            if getattr(config, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(config, name)}")
        for name in ("demo_episodes", "demo_labels"):
            if getattr(config, name) and not config.demo_policy:
                raise ValueError(f"{name} needs demo_policy (a server-side policy, e.g. 'mvp')")
        self.config = config
        self.out_dir = out_dir
        self.progress = progress
        self.on_event = on_event or (lambda event, row: None)
        self.checkpoint_path = os.path.join(out_dir, "checkpoint.pt")
        self.resume = _check_run_dir(out_dir, config, resume)
        os.makedirs(os.path.join(out_dir, "best"), exist_ok=True)
        if config.torch_threads:
            torch.set_num_threads(config.torch_threads)
        self._server = None
        if endpoint is None:
            self._server = atcsim.LocalServer(threads=2)
            endpoint = self._server.endpoint
        self.endpoint = endpoint
        with open(os.path.join(out_dir, "config.json"), "w") as f:
            json.dump(asdict(config), f, indent=1)

    def _write_best_index(self, best: List[Dict]) -> None:
        with open(os.path.join(self.out_dir, "best", "index.json"), "w") as f:
            json.dump(best, f, indent=1)

    def _save_best(self, best: List[Dict], policy: Policy, episode: int, score: float) -> None:
        c = self.config
        if len(best) >= c.keep_best and score <= min(b["score"] for b in best):
            return
        path = os.path.join(self.out_dir, "best", f"model_ep{episode:06d}.pt")
        policy.save(path, {"episode": episode, "validation_reward": score})
        best.append({"episode": episode, "score": score, "path": path})
        best.sort(key=lambda b: -b["score"])
        while len(best) > c.keep_best:
            os.remove(best.pop()["path"])
        self._write_best_index(best)

    def _rank_best(self, best: List[Dict], venv) -> None:
        """Orders the kept models by their mean reward on the selection scenarios, best first,
        and records each one's figures there in best/index.json. Twenty validation scenarios
        rank neighbouring models largely by chance (docs/decisions.md, Learner)."""
        n = self.config.selection_scenarios
        indices = range((1 << 32) - n, 1 << 32)  # training starts below 2^31 and counts up
        for b in best:
            s = summarize(run_scenarios(venv, Policy.load(b["path"]), "train", indices))
            b["selection"] = {k: s[k] for k in ("reward", "intrusions", "actions_per_aircraft",
                                                "distance_overhead", "exited")}
        best.sort(key=lambda b: -b["selection"]["reward"])
        self._write_best_index(best)

    def _learn_from_demonstrations(self, sac: SAC, buffer: ReplayBuffer, spec,
                                   rng: np.random.Generator) -> None:
        """Cloning, then the critics' warm-up, on the demonstrations in the buffer."""
        c = self.config
        demo = np.flatnonzero(buffer.demo[:len(buffer)])
        if c.bc_updates > 0 and len(demo):
            acts = np.abs(buffer.label[demo] - spec.no_action()).max(-1) > 1e-6
            groups = [g for g in (demo[acts], demo[~acts]) if len(g)]
            half = c.sac.batch_size // len(groups)
            for _ in range(c.bc_updates):
                idx = np.concatenate([g[rng.integers(0, len(g), half)] for g in groups])
                sac.clone(buffer.obs[idx], buffer.label[idx])
        for _ in range(c.critic_warmup_updates if len(buffer) else 0):
            sac.update(*buffer.sample(c.sac.batch_size, rng), learn_actor=False)

    def run(self) -> Dict[str, Any]:
        c = self.config
        venv = atcsim.vector_env(c.env_config(), c.num_envs, endpoint=self.endpoint, seed=c.seed)
        val_env = atcsim.vector_env(c.env_config(), min(c.validation_scenarios, 20),
                                    endpoint=self.endpoint)
        spec = venv.spec
        rng = np.random.default_rng(c.seed)
        sac = SAC(spec.obs_dim, spec.action_dim, c.sac, seed=c.seed)
        buffer = ReplayBuffer(c.sac.buffer_size, spec.obs_dim, spec.action_dim, c.sac.gamma)
        returns = NStepReturns(c.sac.n_step, c.sac.gamma, (c.num_envs, spec.num_agents),
                               spec.obs_dim, spec.action_dim)
        state = {"episodes": 0, "env_steps": 0, "next_train": c.seed * 1_000_003 % (1 << 31),
                 "learning_from_step": None,  # env steps when the demonstrations ended
                 "wall_s": 0.0, "best": [], "timing": {"step": 0.0, "update": 0.0, "act": 0.0,
                                                       "validate": 0.0, "updates": 0}}
        if self.resume:
            ck = torch.load(self.checkpoint_path, weights_only=False)
            sac.load_state_dict(ck["sac"])
            normalizer = ObsNormalizer.from_state_dict(ck["normalizer"])
            if "replay" in ck:
                buffer.load_state_dict(ck["replay"])
            state = ck["state"]
            state.setdefault("learning_from_step", 0)  # a run from before demonstrations
            rng.bit_generator.state = ck["rng"]
        else:
            normalizer = ObsNormalizer.from_rollouts(venv, spec, c.normalizer_episodes)
        logs = _Logs(self.out_dir, self.resume)
        timing = state["timing"]
        start = time.perf_counter() - state["wall_s"]
        budget_s = c.max_minutes * 60 if c.max_minutes > 0 else float("inf")

        def wall():
            return time.perf_counter() - start

        def take_train_indices(n):
            first = state["next_train"]
            state["next_train"] = (first + n) % (1 << 32)
            return [(first + k) % (1 << 32) for k in range(n)]

        def policy_now() -> Policy:
            return Policy(sac.actor, normalizer, c.env_config())

        def checkpoint():
            t = time.perf_counter()
            state["wall_s"] = wall()
            ck = {"sac": sac.state_dict(), "normalizer": normalizer.state_dict(), "state": state,
                  "rng": rng.bit_generator.state}
            if c.checkpoint_replay:
                ck["replay"] = buffer.state_dict()
            torch.save(ck, self.checkpoint_path + ".tmp")
            os.replace(self.checkpoint_path + ".tmp", self.checkpoint_path)
            timing["checkpoint"] = timing.get("checkpoint", 0.0) + time.perf_counter() - t
            self.on_event("checkpoint", {"episode": state["episodes"]})

        ids = list(range(c.num_envs))
        obs, info = venv.reset(options={"env_ids": ids, "scenario_set": "train",
                                        "scenario_indices": take_train_indices(c.num_envs)})
        obs, active = obs.copy(), info["active"].copy()
        bar = None
        if self.progress:
            from tqdm import tqdm
            # With a wall-clock budget the episode cap is only a bound: show counts, not an ETA.
            bar = tqdm(total=None if c.max_minutes > 0 else c.episodes, initial=state["episodes"],
                       unit="ep", dynamic_ncols=True, mininterval=2.0)
        recent: List[Dict] = []
        stop = False
        try:
            while state["episodes"] < c.episodes and not stop:
                demonstrating = state["episodes"] < c.demo_episodes
                if not demonstrating and state["learning_from_step"] is None:
                    t3 = time.perf_counter()
                    self._learn_from_demonstrations(sac, buffer, spec, rng)
                    timing["demonstrations"] = time.perf_counter() - t3
                    state["learning_from_step"] = state["env_steps"]
                t0 = time.perf_counter()
                norm = normalizer(obs)
                actions = venv.no_action()
                labels = None
                if demonstrating:
                    actions = venv.policy_actions(c.demo_policy)
                elif active.any():
                    if c.demo_labels:
                        labels = venv.policy_actions(c.demo_policy)
                    if state["env_steps"] < c.sac.random_steps:
                        actions[active] = rng.uniform(-1, 1, (int(active.sum()), spec.action_dim))
                    else:
                        actions[active] = sac.act(norm[active])
                t1 = time.perf_counter()
                next_obs, rew, term, trunc, info = venv.step(actions)
                t2 = time.perf_counter()
                timing["act"] += t1 - t0
                timing["step"] += t2 - t1
                # Truncation is not terminal: the learner bootstraps through it.
                ends = term | trunc | ~info["present"]
                labelled = np.full(ends.shape, demonstrating or labels is not None)
                o, a, r, o2, d, discount, labelled, label = returns.push(
                    norm, actions, rew, normalizer(next_obs), term, info["active"], ends,
                    labelled, actions if labels is None else labels)
                buffer.add(o, a, r, o2, d, demo=labelled, label=label, discount=discount)
                state["env_steps"] += c.num_envs
                t3 = time.perf_counter()
                learned = state["env_steps"] - (state["learning_from_step"] or 0)
                while (not demonstrating and timing["updates"] < learned // c.sac.update_every
                       and len(buffer) >= c.sac.batch_size):
                    sac.update(*buffer.sample(c.sac.batch_size, rng))
                    timing["updates"] += 1
                timing["update"] += time.perf_counter() - t3
                obs, active = next_obs.copy(), info["present"].copy()
                ended = [e for e in info["episodes"] if not e["closed_by_autoreset"]]
                for e in ended:
                    state["episodes"] += 1
                    row = {"episode": state["episodes"], "env_steps": state["env_steps"],
                           "wall_s": round(wall(), 3), "reward": e["episode_return"],
                           "steps": e["steps"], "intrusions": e["intrusions"],
                           "actions": e["actions"],
                           "actions_per_aircraft": e["actions"] / e["num_aircraft"],
                           "distance_overhead": e["distance_overhead"],
                           "exited": e["aircraft_exited"], "alpha": sac.alpha}
                    logs.episode(row)
                    recent = (recent + [row])[-20:]
                    if bar is not None:
                        bar.update(1)
                        bar.set_postfix(reward=f"{np.mean([r['reward'] for r in recent]):.1f}",
                                        intr=f"{np.mean([r['intrusions'] for r in recent]):.1f}",
                                        act=f"{np.mean([r['actions'] for r in recent]):.1f}")
                    # The actor learns only once the demonstrations are over.
                    if (state["episodes"] % c.validate_every == 0
                            and state["episodes"] > c.demo_episodes):
                        tv = time.perf_counter()
                        policy = policy_now()
                        s = summarize(run_scenarios(val_env, policy, "validation",
                                                    range(c.validation_scenarios)))
                        timing["validate"] += time.perf_counter() - tv
                        checked = {"episode": state["episodes"],
                                   "env_steps": state["env_steps"],
                                   "wall_s": round(wall(), 3), "reward": s["reward"],
                                   "intrusions": s["intrusions"],
                                   "actions_per_aircraft": s["actions_per_aircraft"],
                                   "distance_overhead": s["distance_overhead"],
                                   "exited": s["exited"]}
                        logs.validation(checked)
                        self.on_event("validation", checked)
                        self._save_best(state["best"], policy, state["episodes"], s["reward"])
                    if state["episodes"] % c.checkpoint_every == 0:
                        checkpoint()
                    if wall() > budget_s or state["episodes"] >= c.episodes:
                        stop = True
                if ended and not stop:
                    done_ids = [e["env_id"] for e in ended]
                    fresh, finfo = venv.reset(options={
                        "env_ids": done_ids, "scenario_set": "train",
                        "scenario_indices": take_train_indices(len(done_ids))})
                    obs[done_ids] = fresh
                    active[done_ids] = finfo["active"]
            if c.selection_scenarios > 0 and state["best"]:
                tv = time.perf_counter()
                self._rank_best(state["best"], val_env)
                timing["selection"] = time.perf_counter() - tv
        finally:
            if bar is not None:
                bar.close()
            checkpoint()
            policy_now().save(os.path.join(self.out_dir, "final.pt"),
                              {"episode": state["episodes"]})
            logs.close()
            venv.close()
            val_env.close()
        total = wall()
        summary = {
            "episodes": state["episodes"], "env_steps": state["env_steps"], "wall_s": total,
            "updates": timing["updates"],
            "ms_per_update": 1000 * timing["update"] / max(1, timing["updates"]),
            "share_stepping_envs": timing["step"] / total,
            "share_updating": timing["update"] / total,
            "share_acting": timing["act"] / total,
            "share_validating": timing["validate"] / total,
            "share_cloning_and_warmup": timing.get("demonstrations", 0.0) / total,
            "share_ranking_best": timing.get("selection", 0.0) / total,
            "share_checkpointing": timing.get("checkpoint", 0.0) / total,
            "torch_threads": torch.get_num_threads(), "torch": torch.__version__,
            "best": state["best"],
        }
        with open(os.path.join(self.out_dir, "summary.json"), "w") as f:
            json.dump(summary, f, indent=1)
        return summary

    def close(self):
        if self._server is not None:
            self._server.stop()
            self._server = None
