"""Noisy MinAtar (VLOG paper, Sec. 5.2): MinAtar frames with randomly broken pixels as the executor.

Built on the ``minatar`` package (GPL-3.0; a dependency, none of its code is copied here): its
``Environment`` runs the game, this module adds the broken-pixel executor, the clean-frame oracle,
channels-first layout, seeding and truncation.
"""

from __future__ import annotations

import colorsys
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_vlog.envs._optional import import_optional

GAMES: dict[str, str] = {
    "Asterix": "asterix",
    "Breakout": "breakout",
    "Freeway": "freeway",
    "Seaquest": "seaquest",
    "SpaceInvaders": "space_invaders",
}
"""Our game names (as in the env ids) -> minatar's module names."""

BROKEN_VALUE = 2
"""The value of a broken pixel in every channel (clean pixels are 0 or 1)."""


def _game_module_name(game: str) -> str:
    if game in GAMES:
        return GAMES[game]
    if game in GAMES.values():
        return game
    raise ValueError(
        f"unknown MinAtar game {game!r}; choose one of {sorted(GAMES)} (or minatar's names {sorted(GAMES.values())})."
    )


class NoisyMinAtarEnv(gym.Env):
    """
    A MinAtar game whose executor observation has randomly broken pixels.

    Observation: a Dict with

    - ``"observation"`` (executor): the frame, channels first ``(C, 10, 10)``, ``uint8``; each pixel
      is broken with probability ``break_prob`` (a fresh mask every step by default), and a broken
      pixel reads ``2`` in every channel; the other pixels keep their 0/1 values;
    - ``"oracle"``: the clean frame ``(C, 10, 10)``, ``bool``.

    Actions: minatar's full set of 6 (``n, l, u, r, d, f``) as in the paper, or the game's minimal
    set with ``minimal_action_set=True``.

    :param game: ``"Breakout"``, ``"Seaquest"``, ``"SpaceInvaders"``, ``"Freeway"`` or ``"Asterix"``
        (minatar's module names such as ``"space_invaders"`` are accepted too)
    :param break_prob: probability that a pixel breaks (1/8 in the paper), in ``[0, 1]``
    :param fixed_mask: ``False`` (the paper): a fresh mask every step; ``True``: one mask drawn at
        ``reset`` and kept for the whole episode; a ``(10, 10)`` boolean array: always this mask
        (``break_prob`` is then unused)
    :param minimal_action_set: use the game's minimal action set instead of all 6 actions
    :param sticky_action_prob: probability that the previous action is repeated (minatar's default 0.1)
    :param difficulty_ramping: whether the game speeds up over time (minatar's default ``True``; Breakout has no ramping)
    :param max_episode_steps: truncate after this many steps (5000 as in the paper); ``None`` never truncates
    :param render_mode: ``None`` or ``"rgb_array"`` (the noisy frame and the clean frame side by side)
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    observation_space: spaces.Dict
    action_space: spaces.Discrete

    def __init__(
        self,
        game: str = "Breakout",
        break_prob: float = 1 / 8,
        fixed_mask: bool | np.ndarray = False,
        minimal_action_set: bool = False,
        sticky_action_prob: float = 0.1,
        difficulty_ramping: bool = True,
        max_episode_steps: int | None = 5000,
        render_mode: str | None = None,
    ) -> None:
        module_name = _game_module_name(game)
        if not isinstance(break_prob, (int, float, np.floating)) or not 0.0 <= float(break_prob) <= 1.0:
            raise ValueError(f"break_prob must be a probability in [0, 1], got {break_prob!r}.")
        if not isinstance(sticky_action_prob, (int, float, np.floating)) or not 0.0 <= float(sticky_action_prob) <= 1.0:
            raise ValueError(f"sticky_action_prob must be a probability in [0, 1], got {sticky_action_prob!r}.")
        if max_episode_steps is not None and (isinstance(max_episode_steps, bool) or int(max_episode_steps) < 1):
            raise ValueError(f"max_episode_steps must be a positive int or None, got {max_episode_steps!r}.")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}.")

        minatar = import_optional("minatar", "NoisyMinAtarEnv")
        self.game_name = module_name
        self._game = minatar.Environment(
            module_name, sticky_action_prob=float(sticky_action_prob), difficulty_ramping=bool(difficulty_ramping)
        )
        height, width, channels = (int(v) for v in self._game.state_shape())
        self._frame_shape = (channels, height, width)

        self._given_mask: np.ndarray | None = None
        self._mask_per_episode = False
        if isinstance(fixed_mask, (bool, np.bool_)):
            self._mask_per_episode = bool(fixed_mask)
        else:
            mask = np.asarray(fixed_mask)
            if mask.shape != (height, width) or not (mask.dtype == bool or np.isin(mask, (0, 1)).all()):
                raise ValueError(
                    f"fixed_mask must be True, False or a ({height}, {width}) array of booleans, "
                    f"got an array of shape {mask.shape} and dtype {mask.dtype}."
                )
            self._given_mask = mask.astype(bool)
        self.break_prob = float(break_prob)
        self.sticky_action_prob = float(sticky_action_prob)
        self.difficulty_ramping = bool(difficulty_ramping)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.render_mode = render_mode

        if minimal_action_set:
            self.action_set = [int(a) for a in self._game.minimal_action_set()]
        else:
            self.action_set = list(range(int(self._game.num_actions())))
        self.action_space = spaces.Discrete(len(self.action_set))
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(low=0, high=BROKEN_VALUE, shape=self._frame_shape, dtype=np.uint8),
                "oracle": spaces.Box(low=0, high=1, shape=self._frame_shape, dtype=bool),
            }
        )
        self._mask = np.zeros((height, width), dtype=bool)
        self._clean = np.zeros(self._frame_shape, dtype=bool)
        self._noisy = np.zeros(self._frame_shape, dtype=np.uint8)
        self._steps = 0

    @property
    def game(self) -> Any:
        """The underlying ``minatar.Environment`` (read its state; stepping it directly bypasses this env)."""
        return self._game

    @property
    def n_channels(self) -> int:
        """Number of object channels of the game."""
        return self._frame_shape[0]

    @property
    def broken_mask(self) -> np.ndarray:
        """The broken-pixel mask of the last observation, ``(10, 10)`` bool."""
        return self._mask.copy()

    def _draw_mask(self) -> np.ndarray:
        return self.np_random.random(self._mask.shape) < self.break_prob

    def _observe(self) -> dict[str, np.ndarray]:
        if self._given_mask is not None:
            self._mask = self._given_mask
        elif not self._mask_per_episode:
            self._mask = self._draw_mask()
        self._clean = np.ascontiguousarray(np.moveaxis(np.asarray(self._game.state(), dtype=bool), -1, 0))
        noisy = self._clean.astype(np.uint8)
        noisy[:, self._mask] = BROKEN_VALUE
        self._noisy = noisy
        return {"observation": noisy.copy(), "oracle": self._clean.copy()}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        # minatar's game randomness (spawns, sticky actions) gets its own seed from our generator,
        # so reset(seed=s) reproduces game and noise together
        self._game.seed(int(self.np_random.integers(2**31 - 1)))
        self._game.last_action = 0
        self._game.reset()
        if self._mask_per_episode:
            self._mask = self._draw_mask()
        self._steps = 0
        obs = self._observe()
        return obs, {"broken_fraction": float(self._mask.mean())}

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if not self.action_space.contains(action):
            raise ValueError(f"NoisyMinAtarEnv action must be an int in [0, {self.action_space.n}), got {action!r}.")
        reward, done = self._game.act(self.action_set[int(action)])
        self._steps += 1
        terminated = bool(done)
        truncated = (not terminated) and self.max_episode_steps is not None and self._steps >= self.max_episode_steps
        obs = self._observe()
        return obs, float(reward), terminated, bool(truncated), {"broken_fraction": float(self._mask.mean())}

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """The noisy (left) and the clean (right) frame as one RGB image, 10 pixels per cell."""
        if self.render_mode is None:
            gym.logger.warn(
                'NoisyMinAtarEnv.render() needs render_mode="rgb_array" (gymnasium.make(..., render_mode="rgb_array")).'
            )
            return None
        gap = np.full((self._frame_shape[1] * 10, 10, 3), 255, dtype=np.uint8)
        return np.concatenate([frame_to_rgb(self._noisy), gap, frame_to_rgb(self._clean)], axis=1)


def channel_colors(n_channels: int) -> np.ndarray:
    """One distinct RGB colour per channel (``uint8``, shape ``(n_channels, 3)``), evenly spaced hues."""
    rgb = [colorsys.hsv_to_rgb(c / max(n_channels, 1), 0.75, 0.95) for c in range(n_channels)]
    return (np.array(rgb, dtype=np.float64).reshape(n_channels, 3) * 255).astype(np.uint8)


def frame_to_rgb(frame: np.ndarray, scale: int = 10) -> np.ndarray:
    """
    Draw a channels-first MinAtar frame: black background, one colour per channel (the highest
    channel wins where objects overlap), broken pixels (value 2) grey.

    :param frame: ``(C, H, W)`` array with values 0, 1 or 2
    :param scale: pixels per cell
    :return: ``uint8`` image of shape ``(H * scale, W * scale, 3)``
    """
    frame = np.asarray(frame)
    n_channels, height, width = frame.shape
    colors = channel_colors(n_channels)
    img = np.zeros((height, width, 3), dtype=np.uint8)
    for c in range(n_channels):
        img[frame[c] == 1] = colors[c]
    img[(frame == BROKEN_VALUE).all(axis=0)] = (128, 128, 128)
    return np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)
