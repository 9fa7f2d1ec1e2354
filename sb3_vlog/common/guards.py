"""Guards that keep a run from going wrong silently: argument ranges, and non-finite training values.

- :func:`check_int`, :func:`check_range` refuse constructor arguments out of range with a
  message that names the argument, its value and the accepted range.
- :func:`check_finite_observation` refuses a NaN or infinite observation at ``predict``.
- :func:`check_finite_logs` stops training when a logged term (loss, KL, beta, ...) is NaN or
  infinite. It reads only the means the training loop already moves to the CPU for logging, so
  it costs no extra device synchronisation; the per-step values are read only once a mean is
  found non-finite, to name the first bad gradient step.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from numbers import Integral, Real
from typing import Any

import numpy as np
import torch as th


def check_int(name: str, value: Any, minimum: int, owner: str, allowed: Sequence[int] = ()) -> int:
    """
    An integer argument of at least ``minimum`` (or one of ``allowed``).

    :param name: the argument's name (for the message)
    :param value: the value given (an integral float such as ``5e4`` is accepted)
    :param minimum: the smallest accepted value
    :param owner: the class being built (for the message)
    :param allowed: other accepted values (e.g. ``-1`` for SB3's "as many gradient steps as env steps")
    :return: the value as an ``int``
    :raises ValueError: naming the argument, the value and the accepted range
    """
    number: int | None = None
    if isinstance(value, Integral) and not isinstance(value, bool):
        number = int(value)
    elif isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(float(value)) and float(value).is_integer():
        number = int(float(value))  # e.g. learning_starts=5e4
    if number is not None and (number >= minimum or number in allowed):
        return number
    extra = f" (or {', '.join(map(str, allowed))})" if allowed else ""
    raise ValueError(f"{owner}: {name} must be an integer >= {minimum}{extra}, got {value!r}.")


def check_range(
    name: str,
    value: Any,
    low: float,
    high: float,
    owner: str,
    low_open: bool = False,
    high_open: bool = False,
    hint: str = "",
) -> float:
    """
    A finite real argument in ``[low, high]`` (ends excluded with ``low_open`` / ``high_open``).

    :param name: the argument's name
    :param value: the value given
    :param low: lower bound (``-inf`` for none)
    :param high: upper bound (``inf`` for none)
    :param owner: the class being built
    :param low_open: exclude ``low``
    :param high_open: exclude ``high``
    :param hint: a sentence appended to the message (e.g. what the argument means)
    :return: the value as a ``float``
    :raises ValueError: for a non-number, NaN, infinity or a value out of range
    """
    if isinstance(value, Real) and not isinstance(value, bool):
        x = float(value)
        above = x > low if low_open else x >= low
        below = x < high if high_open else x <= high
        if math.isfinite(x) and above and below:
            return x
    if math.isinf(low) and math.isinf(high):
        accepted = "a finite number"
    elif math.isinf(high):
        accepted = f"{'>' if low_open else '>='} {low:g}"
    else:
        accepted = f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    raise ValueError(f"{owner}: {name} must be {accepted}, got {value!r}.{' ' + hint if hint else ''}")


NON_FINITE_HINT = (
    "Look for NaN/inf in the rewards and observations (stable_baselines3.common.vec_env.VecCheckNan finds the step), "
    "inputs far from unit scale (see the input-scale section of 'Make your environment oracle-ready' in the docs), "
    "or a learning rate too high."
)


def check_finite_logs(
    values: Mapping[str, Sequence[th.Tensor]],
    means: np.ndarray,
    owner: str,
    last_step: int,
    env_step: int | None = None,
) -> None:
    """
    Raise when a logged training term is NaN or infinite.

    :param values: name -> one scalar tensor per gradient step (the lists the means were taken of)
    :param means: the mean of each list, in the order of ``values`` (already on the CPU)
    :param owner: the algorithm's name
    :param last_step: the number of gradient steps done after the last entry of the lists
    :param env_step: the env step count, when training online
    :raises FloatingPointError: naming the first gradient step with a non-finite term, and each such term
    """
    if np.isfinite(means).all():
        return
    names = list(values)
    per_step = {name: th.stack(list(values[name])).detach().float().cpu().numpy().reshape(-1) for name in names}
    n = max(len(v) for v in per_step.values())
    first = next((i for i in range(n) if any(i < len(v) and not np.isfinite(v[i]) for v in per_step.values())), n - 1)
    bad = {name: float(v[first]) for name, v in per_step.items() if first < len(v) and not np.isfinite(v[first])}
    if not bad:  # the mean overflowed while every value is finite
        bad = {name: float(m) for name, m in zip(names, means, strict=True) if not np.isfinite(m)}
    step = last_step - n + first + 1
    where = f"gradient step {step}" + (f" (env step {env_step})" if env_step is not None else "")
    terms = ", ".join(f"{name}={value}" for name, value in bad.items())
    raise FloatingPointError(f"{owner}: training stopped at {where}: non-finite {terms}. {NON_FINITE_HINT}")


def check_finite_parameters(module: th.nn.Module, owner: str) -> None:
    """
    Refuse a model whose weights hold NaN or infinity (it diverged): its greedy actions would be
    meaningless (an argmax over NaN is action 0 everywhere).

    :param module: the network (e.g. ``model.policy``)
    :param owner: what it is, for the message (e.g. the file it was loaded from)
    :raises FloatingPointError: naming the first non-finite parameter
    """
    for name, param in module.named_parameters():
        if not bool(th.isfinite(param).all()):
            raise FloatingPointError(
                f"{owner}: the weights hold NaN/inf (parameter {name!r}): the model diverged in training; retrain it."
            )


def check_finite_observation(observation: Mapping[str, Any], owner: str) -> None:
    """
    Refuse an observation with NaN or infinite values in a float key: a Q network's argmax over NaN
    values is action 0, so acting on it would go wrong without a word.

    :param observation: the Dict observation (the keys acted on)
    :param owner: who acts (for the message)
    :raises ValueError: naming the keys with non-finite values
    """
    bad = []
    for key, value in observation.items():
        if isinstance(value, th.Tensor):
            finite = not value.is_floating_point() or bool(th.isfinite(value).all())
        else:
            array = np.asarray(value)
            finite = not np.issubdtype(array.dtype, np.floating) or bool(np.isfinite(array).all())
        if not finite:
            bad.append(key)
    if bad:
        raise ValueError(
            f"{owner}.predict: the observation has NaN or infinite values in {bad}; the greedy action of such an "
            "input is meaningless (the argmax of NaN Q-values is action 0). Fix the env or its wrapper, or replace "
            "the values (e.g. numpy.nan_to_num) before predict."
        )
