"""Pictures (matplotlib, PNG): training curves, and one scenario's flown tracks with start and
exit points, intrusion positions and the executed commands."""

from __future__ import annotations

import csv
import math
from typing import Callable, Dict, List, Optional

import numpy as np

from atcsim.render import exit_on_border


def _matplotlib():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _read_csv(path: str) -> Dict[str, np.ndarray]:
    with open(path) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def _rolling(values: np.ndarray, window: int) -> np.ndarray:
    if len(values) < 2:
        return values
    window = max(1, min(window, len(values)))
    kernel = np.ones(window) / window
    padded = np.concatenate([np.full(window - 1, values[0]), values])
    return np.convolve(padded, kernel, mode="valid")


def training_curves(run_dirs: Dict[str, str], path: str, window: int = 20) -> None:
    """Reward, intrusions and actions per episode (rolling mean) with validation points, one line
    per run."""
    plt = _matplotlib()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for label, run_dir in run_dirs.items():
        train = _read_csv(f"{run_dir}/train.csv")
        val = _read_csv(f"{run_dir}/validation.csv")
        if not train:
            continue
        for ax, key, vkey, title in zip(
                axes, ("reward", "intrusions", "actions_per_aircraft"),
                ("reward", "intrusions", "actions_per_aircraft"),
                ("episode reward", "intrusions per episode", "actions per aircraft")):
            line, = ax.plot(train["episode"], _rolling(train[key], window), lw=1,
                            label=f"{label} (train, mean of {window})")
            if val:
                ax.plot(val["episode"], val[vkey], "o", ms=3, color=line.get_color(), alpha=0.8,
                        label=f"{label} (validation)")
            ax.set_title(title)
            ax.set_xlabel("episode")
            ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def record_scenario(venv, policy: Optional[Callable], scenario_set: str, index: int) -> Dict:
    """Plays one scenario in a 1-env vector env made with ``with_state=True``; returns tracks
    [steps + 1, A, 4], the executed commands and the intrusion positions."""
    from atcsim.learn.rollout import run_scenarios
    states: List[np.ndarray] = []

    def on_reset(ids, o, info):
        states.append(info["state"][0].copy())

    def on_step(ids, o, a, info):
        states.append(info["state"][0].copy())

    episode = run_scenarios(venv, policy, scenario_set, [index], on_step=on_step,
                            on_reset=on_reset)[0]
    tracks = np.stack(states)
    commands, intrusions = [], []
    for k in range(1, len(tracks)):
        prev, cur = tracks[k - 1], tracks[k]
        for i in range(cur.shape[0]):
            if prev[i, 3] > 0:
                turn = (cur[i, 2] - prev[i, 2] + 180) % 360 - 180
                if abs(turn) > 1e-9:
                    commands.append((prev[i, 0], prev[i, 1], turn))
        live = np.flatnonzero(cur[:, 3] > 0)
        for a in range(len(live)):
            for b in range(a + 1, len(live)):
                i, j = live[a], live[b]
                if math.hypot(cur[i, 0] - cur[j, 0], cur[i, 1] - cur[j, 1]) < 5.0:
                    intrusions.append(((cur[i, 0] + cur[j, 0]) / 2, (cur[i, 1] + cur[j, 1]) / 2))
    return {"tracks": tracks, "commands": commands, "intrusions": intrusions, "episode": episode}


def scenario_picture(recordings: Dict[str, Dict], path: str, side: float = 120.0) -> None:
    """One panel per recording (e.g. the policy and no action) of the same scenario."""
    plt = _matplotlib()
    fig, axes = plt.subplots(1, len(recordings), figsize=(6.5 * len(recordings), 6.5),
                             squeeze=False)
    for ax, (label, rec) in zip(axes[0], recordings.items()):
        tracks = rec["tracks"]
        ax.add_patch(plt.Rectangle((0, 0), side, side, fill=False, lw=1.5, color="k"))
        for i in range(tracks.shape[1]):
            alive = np.flatnonzero(tracks[:, i, 3] > 0)
            last = min(alive[-1] + 1, len(tracks) - 1) if len(alive) else 0
            xs, ys = tracks[:last + 1, i, 0], tracks[:last + 1, i, 1]
            line, = ax.plot(xs, ys, lw=1)
            ax.plot(xs[0], ys[0], "o", color=line.get_color(), ms=5)
            ex, ey = exit_on_border(tracks[0, i, 0], tracks[0, i, 1], tracks[0, i, 2], side)
            ax.plot(ex, ey, "x", color=line.get_color(), ms=8, mew=2)
        if rec["intrusions"]:
            ix, iy = zip(*rec["intrusions"])
            ax.plot(ix, iy, "o", mfc="none", mec="red", ms=9, label="intrusion (midpoint)")
        if rec["commands"]:
            cx, cy, turn = zip(*rec["commands"])
            ax.scatter(cx, cy, marker="^", c=np.sign(turn), cmap="coolwarm", s=25, zorder=5,
                       label="executed turn (red right, blue left)")
        e = rec["episode"]
        ax.set_title(f"{label}: {e['intrusions']} intrusions, {e['actions']} actions, "
                     f"overhead {e['distance_overhead']:.3f}", fontsize=10)
        ax.set_xlim(-5, side + 5)
        ax.set_ylim(-5, side + 5)
        ax.set_aspect("equal")
        ax.set_xlabel("x (NM, east)")
        ax.set_ylabel("y (NM, north)")
        ax.legend(loc="lower left", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
