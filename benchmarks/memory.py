"""Replay-buffer memory (bytes per transition) and sampling time: CompactDictReplayBuffer vs SB3's DictReplayBuffer.

Both buffers are filled with the same transitions, collected the way SB3's off-policy loop stores
them (``terminal_observation`` replaces the next observation of finished episodes), from the real
envs with uniformly random valid actions: ``sb3_vlog/Mahjong-v0`` (executor 93x34 bool, oracle
18x34 bool, 54 actions with next-state masks) and ``sb3_vlog/NoisyMinAtar-Breakout-v0`` (executor
(4, 10, 10) uint8 with values 0..2, oracle (4, 10, 10) bool). ``--source synthetic`` uses random
observations of the same shapes and episodes of mean length ``--episode-length`` instead.

Memory is measured from the arrays each buffer has allocated (every numpy array among its
attributes, the side pool at its allocated capacity), divided by the buffer's capacity in
transitions. The last line is ``mahjong bytes/transition ratio (ours/sb3): X``.

Usage::

    python benchmarks/memory.py                       # 20,000 transitions per buffer
    python benchmarks/memory.py --buffer-size 100000 --source synthetic
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Iterator
from copy import deepcopy
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.vec_env import DummyVecEnv
from tqdm import tqdm

from sb3_vlog.commands.parsing import CommandParser
from sb3_vlog.common.buffers import NEXT_ACTION_MASK_KEY, CompactDictReplayBuffer, MaskedDictReplayBuffer

Transition = tuple[dict[str, np.ndarray], dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]
PAPER_MAHJONG_TRANSITIONS = 23_000_000


def array_nbytes(buffer: object) -> int:
    """Bytes of every numpy array held by the buffer's attributes (directly or in a dict)."""
    total = 0
    for value in vars(buffer).values():
        if isinstance(value, np.ndarray):
            total += value.nbytes
        elif isinstance(value, dict):
            total += sum(v.nbytes for v in value.values() if isinstance(v, np.ndarray))
    return total


def env_transitions(env_id: str, n_steps: int, seed: int) -> Iterator[Transition]:
    """SB3-style transitions of one env (``n_envs=1``) with random valid actions and next-state masks."""
    import gymnasium as gym

    import sb3_vlog.envs  # noqa: F401  (registers the env ids)

    venv = DummyVecEnv([lambda: gym.make(env_id)])
    venv.seed(seed)
    rng = np.random.default_rng(seed)
    n_actions = int(venv.action_space.n)  # type: ignore[attr-defined]
    has_masks = venv.has_attr("action_masks")

    def masks() -> np.ndarray:
        return np.stack(venv.env_method("action_masks")) if has_masks else np.ones((1, n_actions), dtype=bool)

    obs, current_masks = venv.reset(), masks()
    for _ in range(n_steps):
        action = np.array([rng.choice(np.flatnonzero(current_masks[0]))])
        new_obs, reward, done, infos = venv.step(action)
        next_obs = deepcopy(new_obs)
        current_masks = masks()
        if done[0] and infos[0].get("terminal_observation") is not None:
            for key in next_obs:
                next_obs[key][0] = infos[0]["terminal_observation"][key]
        # the next state's mask (the terminal state's mask is not used by the target: all valid)
        infos[0][NEXT_ACTION_MASK_KEY] = np.ones(n_actions, dtype=bool) if done[0] else current_masks[0]
        yield obs, next_obs, action, reward, done, infos  # type: ignore[misc]
        obs = new_obs


def synthetic_transitions(
    space: spaces.Dict, n_actions: int, n_steps: int, episode_length: float, seed: int
) -> Iterator[Transition]:
    """Random observations of ``space``; each step ends the episode with probability 1 / ``episode_length``."""
    rng = np.random.default_rng(seed)

    def draw() -> dict[str, np.ndarray]:
        out = {}
        for key, sub in space.spaces.items():
            assert isinstance(sub, spaces.Box)
            high = int(np.max(sub.high))
            out[key] = rng.integers(0, high + 1, (1, *sub.shape)).astype(sub.dtype)
        return out

    obs = draw()
    for _ in range(n_steps):
        next_obs = draw()
        done = np.array([rng.random() < 1 / episode_length])
        infos = [{NEXT_ACTION_MASK_KEY: rng.random(n_actions) < 0.5, "TimeLimit.truncated": False}]
        yield obs, next_obs, rng.integers(n_actions, size=1), rng.normal(size=1).astype(np.float32), done, infos
        obs = draw() if done[0] else next_obs


def fill(buffers: list[Any], transitions: Iterator[Transition], n_steps: int, label: str) -> int:
    """Add every transition to every buffer; returns the number of episode ends."""
    episodes = 0
    for obs, next_obs, action, reward, done, infos in tqdm(transitions, total=n_steps, desc=f"filling {label}", leave=False):
        for buffer in buffers:
            buffer.add(deepcopy(obs), deepcopy(next_obs), action, reward, done, deepcopy(infos))
        episodes += int(done[0])
    return episodes


def sample_time_us(buffer: Any, batch_size: int, repeats: int, seed: int) -> float:
    """Median wall time of ``buffer.sample(batch_size)`` in microseconds."""
    np.random.seed(seed)
    for _ in range(10):
        buffer.sample(batch_size)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        buffer.sample(batch_size)
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e6)


def as_float_space(space: spaces.Dict, key: str) -> spaces.Dict:
    """``space`` with ``key`` as a float32 Box of the same bounds (the float variant of the MinAtar executor)."""
    sub = space[key]
    assert isinstance(sub, spaces.Box)
    subs = dict(space.spaces)
    subs[key] = spaces.Box(sub.low.astype(np.float32), sub.high.astype(np.float32), dtype=np.float32)
    return spaces.Dict(subs)


def run_domain(
    name: str,
    space: spaces.Dict,
    n_actions: int,
    make_transitions: Callable[[], Iterator[Transition]],
    args: argparse.Namespace,
    masks: bool,
) -> float:
    """Fill both buffers, print bytes per transition and sample times; returns the ours/sb3 bytes ratio."""
    action_space = spaces.Discrete(n_actions)
    kwargs: dict[str, Any] = {"device": "cpu"}
    buffers: dict[str, Any] = {
        "sb3 DictReplayBuffer": DictReplayBuffer(args.buffer_size, space, action_space, **kwargs),
        "ours CompactDictReplayBuffer": CompactDictReplayBuffer(
            args.buffer_size, space, action_space, store_action_masks=masks, **kwargs
        ),
    }
    if masks:
        buffers["MaskedDictReplayBuffer"] = MaskedDictReplayBuffer(
            args.buffer_size, space, action_space, store_action_masks=True, **kwargs
        )
    float_space = as_float_space(space, "observation") if name == "minatar" else None
    if float_space is not None:
        buffers["sb3 DictReplayBuffer, float32 executor"] = DictReplayBuffer(
            args.buffer_size, float_space, action_space, **kwargs
        )
        buffers["ours, float32 executor"] = CompactDictReplayBuffer(args.buffer_size, float_space, action_space, **kwargs)
    episodes = fill(list(buffers.values()), make_transitions(), args.buffer_size, name)

    ours = buffers["ours CompactDictReplayBuffer"]
    assert array_nbytes(ours) == ours.nbytes
    capacity = args.buffer_size
    per_transition = {label: array_nbytes(buffer) / capacity for label, buffer in buffers.items()}
    shapes = ", ".join(f"{key} {sub.shape} {np.dtype(sub.dtype).name}" for key, sub in space.spaces.items())
    print(f"{name}: {shapes}, {n_actions} actions{' with next-state masks' if masks else ''}")
    print(
        f"  {capacity} transitions, {episodes} episode ends; "
        f"next observations in the side pool: {ours.n_pooled_next_observations} ({ours._pool_capacity} rows allocated)"
    )
    for label, value in per_transition.items():
        print(f"  bytes/transition {label}: {value:,.1f}")
    th.set_num_threads(1)
    for label, buffer in buffers.items():
        print(
            f"  sample() batch {args.batch_size} {label}: "
            f"{sample_time_us(buffer, args.batch_size, args.sample_repeats, args.seed):.0f} us"
        )
    ratio = per_transition["ours CompactDictReplayBuffer"] / per_transition["sb3 DictReplayBuffer"]
    if name == "mahjong":
        gigabytes = {label: value * PAPER_MAHJONG_TRANSITIONS / 1e9 for label, value in per_transition.items()}
        print(
            f"  the paper's 23M-transition Mahjong dataset: sb3 {gigabytes['sb3 DictReplayBuffer']:.1f} GB, "
            f"ours {gigabytes['ours CompactDictReplayBuffer']:.1f} GB"
        )
    print(f"  bytes/transition ratio ours/sb3 DictReplayBuffer: {ratio:.4f}")
    return ratio


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options."""
    parser = CommandParser(
        prog="python benchmarks/memory.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--buffer-size", type=int, default=20_000, help="transitions per buffer (filled completely)")
    parser.add_argument("--source", choices=("env", "synthetic"), default="env", help="real envs or random observations")
    parser.add_argument("--episode-length", type=float, default=22.0, help="mean episode length of --source synthetic")
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--sample-repeats", type=int, default=500)
    parser.add_argument("--seed", type=int, default=0)
    return parser


def main() -> None:
    parser = build_parser()
    args = parser.parse_args()
    if args.buffer_size < args.batch_size:
        parser.error(f"--buffer-size {args.buffer_size} is smaller than --batch-size {args.batch_size}.")

    minatar = spaces.Dict(
        {"observation": spaces.Box(0, 2, (4, 10, 10), np.uint8), "oracle": spaces.Box(0, 1, (4, 10, 10), bool)}
    )
    mahjong = spaces.Dict({"observation": spaces.Box(0, 1, (93, 34), bool), "oracle": spaces.Box(0, 1, (18, 34), bool)})
    print(f"source: {args.source}, seed {args.seed}, CPU, torch threads 1 for sampling")
    if args.source == "env":
        run_domain(
            "minatar",
            minatar,
            6,
            lambda: env_transitions("sb3_vlog/NoisyMinAtar-Breakout-v0", args.buffer_size, args.seed),
            args,
            masks=False,
        )
        ratio = run_domain(
            "mahjong",
            mahjong,
            54,
            lambda: env_transitions("sb3_vlog/Mahjong-v0", args.buffer_size, args.seed),
            args,
            masks=True,
        )
    else:
        run_domain(
            "minatar",
            minatar,
            6,
            lambda: synthetic_transitions(minatar, 6, args.buffer_size, args.episode_length, args.seed),
            args,
            masks=False,
        )
        ratio = run_domain(
            "mahjong",
            mahjong,
            54,
            lambda: synthetic_transitions(mahjong, 54, args.buffer_size, args.episode_length, args.seed),
            args,
            masks=True,
        )
    print(f"mahjong bytes/transition ratio (ours/sb3): {ratio:.4f}")


if __name__ == "__main__":
    main()
