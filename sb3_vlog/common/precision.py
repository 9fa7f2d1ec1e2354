"""The ``precision`` option of the algorithms: fp32, or bf16 autocast of the gradient step.

With ``precision="bf16"`` the forward and backward passes of each gradient step run under
:class:`torch.autocast` with ``dtype=torch.bfloat16`` (on CPU or CUDA): the matrix products and
convolutions take bf16 inputs and give bf16 outputs, which on a CPU with AMX or AVX-512-BF16
units (and on Ampere or newer GPUs) run several times faster than fp32 at the paper's Mahjong size.
What needs the precision stays in fp32:

- the master weights, their gradients and the optimizer state (autocast casts a copy of each
  weight to bf16 for the forward pass; the gradient flows back to the fp32 weight);
- everything after the networks: the latent heads and the Q decoder hand their outputs back in
  fp32 (``.float()``, a no-op in fp32), so the Gaussian sample, the KL's exp and log terms, the
  TD target ``r + (1 - done) * gamma * Q_target(x')[a*]``, the losses and their batch means are
  computed in fp32;
- acting (``predict``) and evaluation, which run outside the gradient step, in fp32.

bf16 has fp32's exponent range, so no loss scaling is needed. Where the device has no bf16 units
(a CPU without the ``amx_bf16`` or ``avx512_bf16`` flag, a GPU older than Ampere, another
device), bf16 would be emulated and slower than fp32: the option then warns once and runs in fp32.
"""

from __future__ import annotations

import contextlib
import warnings
from pathlib import Path
from typing import Any, Literal

import torch as th

Precision = Literal["fp32", "bf16"]
PRECISIONS: tuple[str, ...] = ("fp32", "bf16")
"""The accepted values of the ``precision`` option."""

CPU_BF16_FLAGS: tuple[str, ...] = ("amx_bf16", "avx512_bf16")
"""CPU flags of native bf16 arithmetic (Intel AMX, AVX-512-BF16; AMD Zen 4 has the second)."""

_warned: set[str] = set()
"""The fallback messages already shown in this process (each is shown once)."""


def check_precision(precision: Any, owner: str) -> str:
    """
    The ``precision`` argument, checked.

    :param precision: the value given
    :param owner: the class being built (for the message)
    :return: ``"fp32"`` or ``"bf16"``
    :raises ValueError: for any other value, naming the accepted ones
    """
    if isinstance(precision, str) and precision in PRECISIONS:
        return precision
    raise ValueError(
        f"{owner}: precision must be one of {', '.join(map(repr, PRECISIONS))}, got {precision!r}. 'fp32' (the default) "
        "trains in float32; 'bf16' runs the gradient step's forward and backward passes under bfloat16 autocast "
        "(weights, optimizer state and the TD target stay float32)."
    )


def _cpu_flags() -> set[str]:
    """The CPU's feature flags: torch's own detection, else ``/proc/cpuinfo`` (Linux)."""
    capabilities = getattr(th.cpu, "get_capabilities", None)
    if capabilities is not None:
        try:
            return {name for name, value in capabilities().items() if value is True}
        except (RuntimeError, AttributeError):
            pass
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return set()
    for line in text.splitlines():
        if line.startswith("flags"):
            return set(line.partition(":")[2].split())
    return set()


def _cuda_bf16_native() -> bool:
    """Whether the current GPU computes bf16 natively (Ampere or newer, ROCm), not by emulation."""
    try:
        return bool(th.cuda.is_bf16_supported(including_emulation=False))
    except TypeError:  # torch < 2.3 has no including_emulation (and counts native support only)
        return bool(th.cuda.is_bf16_supported())


def bf16_support(device: th.device | str) -> tuple[bool, str]:
    """
    Whether ``device`` computes in bf16 natively, and if not, why.

    :param device: a torch device
    :return: ``(True, "")``, or ``(False, reason)``
    """
    device = th.device(device)
    if device.type == "cuda":
        if th.cuda.is_available() and _cuda_bf16_native():
            return True, ""
        return False, "this GPU has no native bf16 (torch.cuda.is_bf16_supported(including_emulation=False) is False)"
    if device.type == "cpu":
        if not th.backends.mkldnn.is_available():
            return False, "this torch build has no oneDNN (torch.backends.mkldnn), which runs CPU bf16 kernels"
        found = sorted(_cpu_flags() & set(CPU_BF16_FLAGS))
        if found:
            return True, ""
        return False, f"this CPU has none of the bf16 units {' or '.join(CPU_BF16_FLAGS)}"
    return False, f"bf16 autocast is offered on cpu and cuda only, not on {device.type}"


def resolve_precision(precision: str, device: th.device | str, owner: str) -> str:
    """
    The precision a model on ``device`` runs in: ``precision``, or ``"fp32"`` when bf16 was asked
    for and the device cannot compute it natively (with a warning, shown once per process).

    :param precision: the requested precision (``"fp32"`` or ``"bf16"``)
    :param device: the model's device
    :param owner: the class (for the message)
    :return: ``"fp32"`` or ``"bf16"``
    """
    precision = check_precision(precision, owner)
    if precision == "fp32":
        return precision
    supported, reason = bf16_support(device)
    if supported:
        return precision
    message = f"{owner}: precision='bf16' falls back to fp32 on {th.device(device).type}: {reason}; training runs in fp32."
    if message not in _warned:
        _warned.add(message)
        warnings.warn(message, RuntimeWarning, stacklevel=3)
    return "fp32"


def autocast_context(precision: str, device: th.device | str) -> contextlib.AbstractContextManager[Any]:
    """
    The context of a gradient step's forward pass: bf16 autocast on ``device`` for
    ``precision="bf16"`` (already resolved by :func:`resolve_precision`), nothing for ``"fp32"``.

    :param precision: the precision the model runs in
    :param device: the model's device
    """
    if precision == "fp32":
        return contextlib.nullcontext()
    return th.autocast(th.device(device).type, dtype=th.bfloat16)
