"""One seat of four-player Riichi Mahjong on ``pymahjong`` (VLOG paper, Sec. 5.3), with an oracle.

The agent plays seat 0 of pymahjong's four-seat ``MahjongEnv`` (the table that pymahjong's own
``SingleAgentMahjongEnv`` drives, here with a working seed:
:class:`sb3_vlog.envs.mahjong_table.SeededMahjongEnv`); the three other seats are played by opponents
given here (random by default, or any callable / trained model). Compared with
``SingleAgentMahjongEnv`` this env

- returns the Dict executor/oracle observation of the sb3_vlog contract and ``action_masks()``;
- seeds every hand from the env's generator: ``reset(seed=s)`` replays the same wall, dealer and
  random opponents (pymahjong 1.1.2's ``reset(seed=...)`` fails, and without a seed every new
  table deals the same wall);
- accepts callable or model opponents, and checks every action against the legal ones;
- never loads pymahjong's pretrained opponents (that loader is broken in 1.1.2).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol, TypeVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_vlog.envs._optional import import_optional

N_TILE_TYPES = 34
EXECUTOR_CHANNELS = 93
ORACLE_CHANNELS = 18
N_ACTIONS = 54
INITIAL_POINTS = 25_000
WINDS = ("east", "south", "west", "north")

ACTION_MEANINGS: tuple[str, ...] = (
    *(f"discard tile {t}" for t in range(N_TILE_TYPES)),
    "discard red 5m",
    "discard red 5p",
    "discard red 5s",
    "chi left",
    "chi middle",
    "chi right",
    "chi left (red 5)",
    "chi middle (red 5)",
    "chi right (red 5)",
    "pon",
    "pon (red 5)",
    "ankan",
    "minkan",
    "kakan",
    "riichi",
    "ron",
    "tsumo",
    "kyushukyuhai",
    "pass riichi",
    "pass response",
)
"""What each of the 54 actions of pymahjong means (tiles in the order 1-9m, 1-9p, 1-9s, E S W N, white green red)."""

T = TypeVar("T")

ANKAN, KAKAN = 45, 47
"""pymahjong picks the tile of these two actions with numpy's global generator."""


class PredictsActions(Protocol):
    """A trained model: SB3 / sb3_vlog ``predict`` with action masks."""

    def predict(self, observation: Any, *args: Any, **kwargs: Any) -> tuple[Any, Any]: ...


Opponent = str | Callable[[dict[str, np.ndarray], np.ndarray], Any] | PredictsActions
"""``"random"``, a callable ``(obs_dict, mask) -> action``, or a model with ``predict(obs, action_masks=...)``."""


class LegalActionSpace(spaces.Discrete):
    """
    ``Discrete(n)`` whose :meth:`sample` without a mask draws a *legal* action of the env's current
    state, so that generic code that samples the action space (SB3's ``check_env``, random
    exploration) never sends an illegal action. Equal to ``Discrete(n)``; a copy or an unpickled
    space samples like a plain ``Discrete``.

    :param n: number of actions
    :param mask_fn: returns the current boolean mask of legal actions
    """

    def __init__(self, n: int, mask_fn: Callable[[], np.ndarray] | None = None) -> None:
        super().__init__(n)
        self._mask_fn = mask_fn

    def sample(self, mask: Any = None, probability: Any = None) -> np.int64:
        if mask is None and probability is None and self._mask_fn is not None:
            mask = np.asarray(self._mask_fn(), dtype=np.int8)
        return super().sample(mask=mask, probability=probability)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_mask_fn"] = None  # never copy or pickle the env along with its space
        return state


def with_global_numpy_seed(seed: int, fn: Callable[[], T]) -> T:
    """
    Run ``fn`` with numpy's global generator seeded to ``seed``, then put the global generator back
    as it was (so code that draws from it becomes reproducible without disturbing the user's draws).

    :param seed: seed for the global generator during the call
    :param fn: the function to run
    :return: what ``fn`` returns
    """
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        return fn()
    finally:
        np.random.set_state(saved)


def _as_action(value: Any, who: str) -> int:
    arr = np.asarray(value)
    if arr.size != 1 or not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.bool_)):
        if arr.size == 1 and np.issubdtype(arr.dtype, np.floating) and float(arr.reshape(-1)[0]).is_integer():
            return int(arr.reshape(-1)[0])
        raise ValueError(f"{who} returned {value!r}; an action must be one integer in [0, {N_ACTIONS}).")
    return int(arr.reshape(-1)[0])


def _opponent_policy(opponent: Any, seat: int) -> Callable[[dict[str, np.ndarray], np.ndarray], Any] | None:
    """The opponent as a function ``(obs, mask) -> action``; ``None`` for the built-in random player."""
    if isinstance(opponent, str):
        if opponent != "random":
            raise ValueError(
                f"opponent for seat {seat} is {opponent!r}; use 'random', a callable (obs_dict, mask) -> action, "
                "or a model with predict(obs, action_masks=..., deterministic=True) (pymahjong's pretrained-model "
                "paths are not supported: its loader is broken in 1.1.2)."
            )
        return None
    if hasattr(opponent, "predict") and callable(opponent.predict):

        def play(obs: dict[str, np.ndarray], mask: np.ndarray) -> Any:
            action, _ = opponent.predict(obs, action_masks=mask, deterministic=True)
            return action

        return play
    if callable(opponent):
        return opponent
    raise ValueError(
        f"opponent for seat {seat} is {opponent!r} ({type(opponent).__name__}); use 'random', a callable "
        "(obs_dict, mask) -> action, or a model with predict(obs, action_masks=..., deterministic=True)."
    )


def _seeded_table() -> Any:
    """A new seeded four-seat table (:class:`sb3_vlog.envs.mahjong_table.SeededMahjongEnv`), or a clear ImportError."""
    import_optional("pymahjong", "SingleSeatMahjongEnv (sb3_vlog/Mahjong-v0)")
    from sb3_vlog.envs.mahjong_table import SeededMahjongEnv

    return SeededMahjongEnv()


def _full_observation(table: Any, seat: int) -> np.ndarray:
    """The ``(111, 34)`` observation of a seat, also after the hand is over (when pymahjong's getters refuse)."""
    if not table.is_over():
        return table.get_full_obs(seat)
    import pymahjong

    out = np.zeros((EXECUTOR_CHANNELS + ORACLE_CHANNELS, N_TILE_TYPES), dtype=np.int8)
    pymahjong.encv1_encode_table(table.t, seat, True, out)
    return out.astype(bool)


class SingleSeatMahjongEnv(gym.Env):
    """
    One seat of four-player Riichi Mahjong; one hand per episode.

    Observation: a Dict with

    - ``"observation"`` (executor): ``(93, 34)`` bool, pymahjong's encoding of what the agent sees
      (own hand, all discards and calls, dora, scores...); the 34 columns are the tile types;
    - ``"oracle"``: ``(18, 34)`` bool, the three opponents' hands.

    Actions: pymahjong's 54 (see :data:`ACTION_MEANINGS`); :meth:`action_masks` gives the legal
    ones (also in ``info["action_mask"]`` after every ``reset`` and ``step``). Riichi takes two
    decisions: the discard, then ``riichi`` (48) or ``pass riichi`` (52). The terminal observation
    has no legal action; its mask is all ``True`` so that masked maxima stay finite (a terminal
    state is never bootstrapped from).

    Reward: 0 during the hand; at its end, the agent's point change (final score minus the initial
    25,000, riichi deposits included) times ``reward_scale``. ``info`` at the end also carries the
    unscaled ``"payoff"``, all four ``"scores"`` and the ``"result"`` type.

    :param opponents: the players of seats 1, 2, 3: ``"random"`` (uniform over legal actions, from the
        env's generator), a callable ``(obs_dict, mask) -> action``, or a trained model with
        ``predict(obs, action_masks=..., deterministic=True)`` (e.g. an sb3_vlog ``VLOGDQN``); one for all
        three seats, or a sequence of three. ``obs_dict`` is the seat's own Dict observation.
    :param reward_scale: factor on the point change (1.0: raw points as in the paper; ``1e-3`` gives
        rewards of a few units, often handier for online learning)
    :param oya: the dealer seat (0-3); ``None`` draws it from the env's generator every hand
    :param game_wind: the round wind, one of ``"east", "south", "west", "north"``
    :param render_mode: ``None`` or ``"ansi"`` (the four hands and rivers as text)
    """

    metadata = {"render_modes": ["ansi"]}
    observation_space: spaces.Dict
    action_space: spaces.Discrete

    def __init__(
        self,
        opponents: Opponent | Sequence[Opponent] = "random",
        reward_scale: float = 1.0,
        oya: int | None = None,
        game_wind: str = "east",
        render_mode: str | None = None,
    ) -> None:
        if isinstance(opponents, (str, bytes)) or not isinstance(opponents, Sequence):
            seats = [opponents, opponents, opponents]
        else:
            seats = list(opponents)
            if len(seats) != 3:
                raise ValueError(f"opponents must be one opponent or a sequence of 3 (seats 1, 2, 3), got {len(seats)}.")
        self._opponents = [_opponent_policy(opp, seat) for seat, opp in enumerate(seats, start=1)]
        if not np.isfinite(reward_scale) or reward_scale == 0:
            raise ValueError(f"reward_scale must be a finite non-zero number, got {reward_scale!r}.")
        self.reward_scale = float(reward_scale)
        self.oya = self._check_oya(oya)
        self.game_wind = self._check_wind(game_wind)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}.")
        self.render_mode = render_mode

        self._table = _seeded_table()
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(0, 1, shape=(EXECUTOR_CHANNELS, N_TILE_TYPES), dtype=bool),
                "oracle": spaces.Box(0, 1, shape=(ORACLE_CHANNELS, N_TILE_TYPES), dtype=bool),
            }
        )
        self.action_space = LegalActionSpace(N_ACTIONS, mask_fn=self.action_masks)
        self._mask = np.ones(N_ACTIONS, dtype=bool)
        self._scores = [INITIAL_POINTS] * 4
        self._started = False
        self.hands_skipped = 0
        """Hands that ended before the agent had a decision (redealt, counted here)."""

    @staticmethod
    def _check_oya(oya: int | None) -> int | None:
        if oya is not None and (isinstance(oya, bool) or oya not in (0, 1, 2, 3)):
            raise ValueError(f"oya (the dealer seat) must be 0, 1, 2, 3 or None, got {oya!r}.")
        return None if oya is None else int(oya)

    @staticmethod
    def _check_wind(game_wind: str) -> str:
        if game_wind not in WINDS:
            raise ValueError(f"game_wind must be one of {WINDS}, got {game_wind!r}.")
        return game_wind

    @property
    def table(self) -> Any:
        """The underlying ``pymahjong.MahjongEnv`` table (read it; stepping it directly bypasses this env)."""
        return self._table

    # ----------------------------------------------------------------- table helpers
    def _legal(self) -> np.ndarray:
        return np.asarray(self._table.get_valid_actions(nhot=True), dtype=bool)

    def _table_step(self, seat: int, action: int) -> None:
        if action in (ANKAN, KAKAN):
            # pymahjong picks the kan tile with numpy's global generator (when several tiles qualify)
            seed = int(self.np_random.integers(2**31 - 1))
            with_global_numpy_seed(seed, lambda: self._table.step(seat, action))
        else:
            self._table.step(seat, action)

    def _seat_observation(self, seat: int) -> dict[str, np.ndarray]:
        full = _full_observation(self._table, seat)
        return {"observation": full[:EXECUTOR_CHANNELS].copy(), "oracle": full[EXECUTOR_CHANNELS:].copy()}

    def _play_opponents(self) -> None:
        table = self._table
        while not table.is_over() and table.get_curr_player_id() != 0:
            seat = int(table.get_curr_player_id())
            legal = self._legal()
            policy = self._opponents[seat - 1]
            if policy is None:
                action = int(self.np_random.choice(np.flatnonzero(legal)))
            else:
                action = _as_action(policy(self._seat_observation(seat), legal.copy()), f"opponent at seat {seat}")
                if not 0 <= action < N_ACTIONS or not legal[action]:
                    raise ValueError(
                        f"opponent at seat {seat} chose action {action}, which is illegal here; legal actions are "
                        f"{np.flatnonzero(legal).tolist()}. Opponents must respect the mask they are given "
                        "(pass action_masks to predict, or pick from np.flatnonzero(mask))."
                    )
            self._table_step(seat, action)

    def _observe(self) -> dict[str, np.ndarray]:
        self._mask = np.ones(N_ACTIONS, dtype=bool) if self._table.is_over() else self._legal()
        return self._seat_observation(0)

    # ----------------------------------------------------------------- gym API
    def action_masks(self) -> np.ndarray:
        """Boolean mask of the agent's legal actions in the current state (all ``True`` after the hand ends)."""
        return self._mask.copy()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """
        Deal a new hand and play the opponents until the agent's first decision.

        :param seed: seeds the env's generator (wall, dealer, random opponents)
        :param options: ``{"oya": seat, "game_wind": wind}`` for this hand only
        """
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"oya", "game_wind"}
        if unknown:
            raise ValueError(
                f"unknown reset options {sorted(unknown)}; SingleSeatMahjongEnv.reset accepts 'oya' and 'game_wind'."
            )
        oya = self._check_oya(options.get("oya", self.oya))
        wind = self._check_wind(options.get("game_wind", self.game_wind))
        skipped = 0
        while True:
            dealer = int(self.np_random.integers(4)) if oya is None else oya
            self._table.reset(seed=int(self.np_random.integers(2**31 - 1)), oya=dealer, game_wind=wind, scores=self._scores)
            self._play_opponents()
            if not self._table.is_over():
                break
            skipped += 1  # the hand ended before the agent had a decision: deal another
        self.hands_skipped += skipped
        self._started = True
        obs = self._observe()
        return obs, {"action_mask": self._mask.copy(), "oya": dealer, "hands_skipped": skipped}

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if not self._started or self._table.is_over():
            raise ValueError("SingleSeatMahjongEnv.step() called with no hand in progress; call reset() first.")
        act = _as_action(action, "the agent")
        if not 0 <= act < N_ACTIONS or not self._mask[act]:
            raise ValueError(
                f"action {act} is illegal here; legal actions are {np.flatnonzero(self._mask).tolist()} "
                "(use env.action_masks(), or a masked algorithm)."
            )
        self._table_step(0, act)
        self._play_opponents()
        terminated = bool(self._table.is_over())
        obs = self._observe()
        info: dict[str, Any] = {"action_mask": self._mask.copy()}
        reward = 0.0
        if terminated:
            result = self._table.t.get_result()
            scores = [int(s) for s in result.score]
            payoff = scores[0] - self._scores[0]
            reward = payoff * self.reward_scale
            info.update(payoff=payoff, scores=scores, result=str(result.result_type).split(".")[-1])
        return obs, float(reward), terminated, False, info

    def render(self) -> str | None:  # type: ignore[override]
        """The four seats (hand, river, status) as text."""
        if self.render_mode is None:
            gym.logger.warn(
                'SingleSeatMahjongEnv.render() needs render_mode="ansi" (gymnasium.make(..., render_mode="ansi")).'
            )
            return None
        players = self._table.t.players
        names = ["seat 0 (agent)", "seat 1", "seat 2", "seat 3"]
        return "\n".join(f"[{name}]\n{players[i].to_string()}" for i, name in enumerate(names))
