"""The ``flush_denormal`` option of the algorithms: subnormal floats read and written as zero in ``learn()``.

A float32 below 1.2e-38 in magnitude is *subnormal*, and x86 CPUs compute with it tens of times
more slowly than with a normal float. Adam makes such values and keeps them: a weight whose
gradient is exactly zero (an input or hidden unit that is never active, an output the loss never
reaches) has its moment estimates multiplied by ``beta1 = 0.9`` and ``beta2 = 0.999`` at every
step, and once they are within a few hundred units of the smallest subnormal, the product rounds
back to the same value, so they stay subnormal for the rest of the run. On the 10x10 maze, after 0.6-2.6M
env steps, 58-70% of the Adam state of every DQN-family method was subnormal, and each
``optimizer.step()`` took 13-18 times longer than with the same state flushed to zero; the runs
trained 1.7-2.0 times faster with the flush (``benchmarks/subnormals.py``; the performance page).

With ``flush_denormal=True`` (the default) the algorithms' ``learn()`` runs with
``torch.set_flush_denormal(True)``, which sets the CPU's flush-to-zero and denormals-are-zero
modes, and restores the previous mode when it returns or raises. A value that would have been
subnormal is zero instead: the updates this drops are below ``1e-38 / eps`` times the learning
rate, far below anything float32 weights of order ``1e-2`` can hold. The mode is per CPU thread:
it covers the thread that calls ``learn()`` (all of the work with ``torch.set_num_threads(1)``,
as the runner uses) and not an intra-op thread pool torch started before. It has no effect on
GPU kernels, and on a CPU without the SSE3 instructions it does nothing.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch as th

_SUBNORMAL = 1e-39
"""A float32 subnormal (the smallest normal float32 is about 1.18e-38)."""


def subnormals_flushed() -> bool:
    """Whether this thread's CPU float mode flushes subnormal floats to zero now."""
    return bool((th.tensor([_SUBNORMAL], dtype=th.float32) * 1.0).item() == 0.0)


def check_flush_denormal(value: object, owner: str) -> bool:
    """The ``flush_denormal`` argument, checked: ``True`` or ``False``, else a ``TypeError`` naming ``owner``."""
    if not isinstance(value, bool):
        raise TypeError(f"{owner}: flush_denormal must be True or False, got {value!r}.")
    return value


@contextlib.contextmanager
def flush_subnormals(enabled: bool = True) -> Iterator[None]:
    """
    Run the body with subnormal floats flushed to zero (when ``enabled``), then restore the mode
    this thread had before.

    :param enabled: ``False`` leaves the mode as it is
    """
    if not enabled:
        yield
        return
    before = subnormals_flushed()
    th.set_flush_denormal(True)
    try:
        yield
    finally:
        th.set_flush_denormal(before)
