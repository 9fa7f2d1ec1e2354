"""The observation contract of oracle-guided environments.

An oracle-guided env has a :class:`gymnasium.spaces.Dict` observation space. The *oracle keys*
(default ``("oracle",)``) hold information that only exists in training (the opponents' hands,
the clean frame, the true distance to the goal); every other key is the *executor observation*,
the part the agent sees when it acts.

This module owns that split: it validates a space once (with errors that name the keys found and
the fix), builds the executor / oracle sub-spaces, and splits observation batches. It also provides
:class:`OracleObservationWrapper`, which turns an env that exposes ``get_oracle_obs()`` (or any user
callable) into such a Dict env.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

DEFAULT_ORACLE_KEYS: tuple[str, ...] = ("oracle",)

T = TypeVar("T")


def normalize_oracle_keys(oracle_keys: str | Iterable[str]) -> tuple[str, ...]:
    """
    Turn the user's ``oracle_keys`` argument into a tuple of key names.

    :param oracle_keys: one key name or an iterable of key names
    :return: the key names as a tuple, in the given order
    :raises ValueError: for ``None``, an empty or repeating list, or names that are not strings
    """
    if oracle_keys is None:
        raise ValueError(
            "oracle_keys=None: name the observation key(s) that hold the oracle observation, e.g. "
            f"oracle_keys={DEFAULT_ORACLE_KEYS!r} (the default; leave the argument out to use it)."
        )
    if not isinstance(oracle_keys, str) and not isinstance(oracle_keys, Iterable):
        raise ValueError(f"oracle_keys must be a key name or a list of key names, got {oracle_keys!r}.")
    keys = (oracle_keys,) if isinstance(oracle_keys, str) else tuple(oracle_keys)
    if len(keys) == 0:
        raise ValueError("oracle_keys is empty: name at least one oracle key, e.g. oracle_keys=('oracle',).")
    for key in keys:
        if not isinstance(key, str):
            raise ValueError(f"oracle_keys must be strings, got {key!r} ({type(key).__name__}).")
    if len(set(keys)) != len(keys):
        raise ValueError(f"oracle_keys has duplicates: {list(keys)}.")
    return keys


@dataclass(frozen=True)
class ObservationSplit:
    """
    Which keys of a Dict observation are executor and which are oracle.

    Build it with :meth:`from_space`, which validates the space.

    :param executor_keys: the keys available when acting, in the space's order
    :param oracle_keys: the keys only available in training, in the space's order
    """

    executor_keys: tuple[str, ...]
    oracle_keys: tuple[str, ...]

    @property
    def all_keys(self) -> tuple[str, ...]:
        """Executor keys followed by oracle keys: the input of an oracle (posterior) encoder."""
        return self.executor_keys + self.oracle_keys

    @classmethod
    def from_space(
        cls,
        observation_space: spaces.Space,
        oracle_keys: str | Iterable[str] = DEFAULT_ORACLE_KEYS,
        owner: str = "VLOGDQN",
    ) -> ObservationSplit:
        """
        Validate an observation space against the contract and return its split.

        :param observation_space: the env's observation space
        :param oracle_keys: the names of the oracle keys
        :param owner: the name used in error messages (the algorithm being built)
        :return: the split
        :raises ValueError: for a non-Dict space, a missing oracle key, or a space with no executor key
        """
        keys = normalize_oracle_keys(oracle_keys)
        if not isinstance(observation_space, spaces.Dict):
            raise ValueError(
                f"{owner} needs a gymnasium.spaces.Dict observation space with executor and oracle keys, "
                f"got {type(observation_space).__name__} {observation_space}. Wrap the env with "
                "sb3_vlog.OracleObservationWrapper (it adds the oracle from env.get_oracle_obs() or a callable), "
                "or return a Dict like {'observation': ..., 'oracle': ...}."
            )
        found = list(observation_space.spaces.keys())
        missing = [k for k in keys if k not in observation_space.spaces]
        if missing:
            raise ValueError(
                f"{owner}: oracle key(s) {missing} not in the observation space, which has keys {found}. "
                f"Set oracle_keys=... to the key(s) that hold the oracle observation (e.g. oracle_keys={found[-1:]!r}), "
                "or wrap the env with sb3_vlog.OracleObservationWrapper."
            )
        executor = tuple(k for k in found if k not in keys)
        if not executor:
            raise ValueError(
                f"{owner}: the observation space has keys {found} and all of them are oracle keys {list(keys)}; "
                "at least one executor key (seen when acting) is needed. Remove it from oracle_keys, or add the "
                "executor observation to the Dict (e.g. under 'observation')."
            )
        for key in found:
            sub = observation_space.spaces[key]
            if isinstance(sub, spaces.Dict):
                raise ValueError(
                    f"{owner}: key {key!r} holds a nested Dict space; flatten it into top-level keys "
                    "(gymnasium.wrappers.FlattenObservation or your own wrapper)."
                )
        oracle = tuple(k for k in found if k in keys)
        return cls(executor_keys=executor, oracle_keys=oracle)

    def subspace(self, observation_space: spaces.Dict, keys: Sequence[str]) -> spaces.Dict:
        """
        The Dict sub-space of ``keys`` (in that order).

        :param observation_space: the full observation space
        :param keys: the keys to keep
        :return: a new Dict space
        """
        return spaces.Dict({k: observation_space.spaces[k] for k in keys})

    def executor_space(self, observation_space: spaces.Dict) -> spaces.Dict:
        """The sub-space seen when acting."""
        return self.subspace(observation_space, self.executor_keys)

    def select(self, observation: Mapping[str, T], keys: Sequence[str]) -> dict[str, T]:
        """
        Take ``keys`` out of an observation (a single one or a batch, numpy or torch).

        :param observation: a Dict observation
        :param keys: the keys to take
        :return: a new dict holding only those keys
        :raises ValueError: if one of the keys is absent
        """
        try:
            return {k: observation[k] for k in keys}
        except KeyError as err:
            raise ValueError(
                f"observation has keys {list(observation.keys())} but {err.args[0]!r} is needed "
                f"(executor keys {list(self.executor_keys)}, oracle keys {list(self.oracle_keys)})."
            ) from None

    def executor(self, observation: Mapping[str, T]) -> dict[str, T]:
        """The executor part of an observation; the oracle keys may be absent."""
        return self.select(observation, self.executor_keys)

    def has_oracle(self, observation: Mapping[str, Any]) -> bool:
        """Whether every oracle key is present in ``observation``."""
        return all(k in observation for k in self.oracle_keys)


class OracleObservationWrapper(gym.Wrapper):
    """
    Turn an env into an oracle-guided Dict env.

    The wrapped env's observation goes under ``executor_key`` (or, when it already is a Dict, its
    keys are kept as they are) and the oracle observation under ``oracle_key``. The oracle comes
    from ``oracle_fn(env)`` when given, else from the env's ``get_oracle_obs()`` method (the
    convention of pymahjong and the VLOG authors' code). It is read after every ``reset`` and
    ``step``.

    :param env: the env to wrap
    :param oracle_space: the space of the oracle observation. When ``None``, the env's
        ``oracle_observation_space`` attribute is used; if it has none, a ``ValueError`` says so.
    :param oracle_fn: a callable that receives the unwrapped env and returns the oracle observation;
        ``None`` uses ``env.get_oracle_obs()``
    :param executor_key: the key of the executor observation (when the env's space is not a Dict)
    :param oracle_key: the key of the oracle observation
    """

    def __init__(
        self,
        env: gym.Env,
        oracle_space: spaces.Space | None = None,
        oracle_fn: Callable[[gym.Env], Any] | None = None,
        executor_key: str = "observation",
        oracle_key: str = "oracle",
    ) -> None:
        super().__init__(env)
        if oracle_fn is None:
            try:
                getter = env.get_wrapper_attr("get_oracle_obs")
            except AttributeError:
                raise ValueError(
                    f"{type(env.unwrapped).__name__} has no get_oracle_obs() method; pass "
                    "oracle_fn=lambda env: ... that returns the oracle observation."
                ) from None
            self._oracle_fn: Callable[[], Any] = getter
        else:
            if not callable(oracle_fn):
                raise ValueError(f"oracle_fn must be callable, got {oracle_fn!r}.")
            self._oracle_fn = lambda: oracle_fn(env.unwrapped)
        if oracle_space is None:
            try:
                oracle_space = env.get_wrapper_attr("oracle_observation_space")
            except AttributeError:
                raise ValueError(
                    f"OracleObservationWrapper needs the oracle's space: pass oracle_space=gymnasium.spaces.Box(...) "
                    f"({type(env.unwrapped).__name__} has no oracle_observation_space attribute)."
                ) from None
        assert oracle_space is not None
        base = env.observation_space
        if isinstance(base, spaces.Dict):
            if oracle_key in base.spaces:
                raise ValueError(f"the env's Dict observation already has the key {oracle_key!r}; choose another oracle_key.")
            entries = dict(base.spaces)
            self._dict_obs = True
        else:
            entries = {executor_key: base}
            self._dict_obs = False
        entries[oracle_key] = oracle_space
        self.observation_space = spaces.Dict(entries)
        self._executor_key = executor_key
        self._oracle_key = oracle_key
        self._oracle_space = oracle_space

    def _merge(self, obs: Any) -> dict[str, Any]:
        oracle = self._oracle_fn()
        if isinstance(self._oracle_space, spaces.Box):
            oracle = np.asarray(oracle, dtype=self._oracle_space.dtype).reshape(self._oracle_space.shape)
        out = dict(obs) if self._dict_obs else {self._executor_key: obs}
        out[self._oracle_key] = oracle
        return out

    def reset(self, **kwargs: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        return self._merge(obs), info

    def step(self, action: Any) -> tuple[dict[str, Any], Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._merge(obs), reward, terminated, truncated, info
