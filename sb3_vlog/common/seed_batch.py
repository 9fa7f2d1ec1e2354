"""Seed batch: K seeds of one value method trained in one process, as one batched computation.

:class:`SeedBatch` takes K ordinary models of one class (e.g. K :class:`~sb3_vlog.VLOGDQN` built
with seeds 0..K-1, each on its own env) and trains them in lockstep:

- the K networks become stacked parameters (``torch.func.stack_module_state``); each model's own
  parameters are views of its slice, so ``predict``, evaluation, target updates (SB3's ``_on_step``),
  ``save`` and checkpoints work on the model as they always do;
- acting is one forward pass for the K envs, a gradient step one backward pass for the K losses:
  the model's own :meth:`~sb3_vlog.common.base.GuidedDQNBase.step_losses` (its ``value_terms``,
  double-DQN target, ``value_loss``, VLOG's KL with ``prior_kl_scale``) run under
  ``torch.func.vmap`` over ``torch.func.functional_call``, so the update is the single model's code;
- one optimizer of the model's class and settings over the stacked tensors (Adam is elementwise:
  K independent Adams), and for VLOG the K betas as one vector stepped by the model's
  :class:`~sb3_vlog.common.latent.AdaptiveBeta` rule (Eq. 3), elementwise;
- each seed keeps its own random streams (:class:`SeedStreams`: NumPy's and torch's global states,
  swapped in while that seed acts, samples its replay buffer, draws its latent noise or runs its
  callbacks), its replay buffer, epsilon-greedy, learning starts, target updates and callbacks.

The encoders may be MLPs or the paper's CNNs (:data:`BATCHED_CNNS`: MinAtar's and Mahjong's), whose
convolutions ``vmap`` runs as one grouped convolution over the K seeds. What it cannot run is refused
with a one-line reason (:func:`check_seed_batch`): a class that has not opted in
(``seed_batch_supported``), a convolution outside those encoders, gradient clipping, episode-based
``train_freq``, models whose settings differ, or ``bf16`` where it would run.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import TrainFrequencyUnit
from torch import nn
from torch.func import functional_call, stack_module_state, vmap
from torch.utils._pytree import tree_map

from sb3_vlog.common.base import GuidedDQNBase
from sb3_vlog.common.latent import AdaptiveBeta, latent_noise, recorded_noise, replayed_noise
from sb3_vlog.common.replay_samples import OracleReplayBufferSamples
from sb3_vlog.common.subnormals import flush_subnormals
from sb3_vlog.common.torch_layers import MahjongCNN, MinAtarCNN

SEED_BATCH_ATTR = "seed_batch_supported"
"""The class attribute by which an algorithm class says the seed batch runs it (set on the class itself)."""

COMPARED_SETTINGS = (
    "learning_starts",
    "batch_size",
    "gamma",
    "tau",
    "gradient_steps",
    "target_update_interval",
    "exploration_initial_eps",
    "exploration_final_eps",
    "exploration_fraction",
    "precision",
    "policy_kwargs",
    "beta_init",
    "target_kl",
    "prior_kl_scale",
)
"""Settings every model of a batch must share (they run in lockstep on one update)."""

BATCHED_CNNS: tuple[type[nn.Module], ...] = (MinAtarCNN, MahjongCNN)
"""The convolutional encoders the batch runs (exactly these classes): their layers run under ``vmap`` (a
convolution over K seeds' weights becomes one grouped convolution), their CPU fast paths step aside there
(:func:`~sb3_vlog.common.torch_layers.under_vmap`), and one batched step equals K single steps (the tests)."""

CONV_LAYERS = (nn.Conv1d, nn.Conv2d, nn.Conv3d, nn.ConvTranspose1d, nn.ConvTranspose2d, nn.ConvTranspose3d)


def check_seed_batch(models: Sequence[GuidedDQNBase], allow_bf16: bool = False) -> None:
    """
    :param allow_bf16: let models whose gradient steps run in bf16 through (for measurements only:
        the batch's bf16 learning has not been compared with the single model's)
    :raises ValueError: in one line, naming why these models cannot train as one seed batch
    """
    if len(models) < 1:
        raise ValueError("SeedBatch needs at least one model.")
    lead = models[0]
    cls = type(lead)
    if not cls.__dict__.get(SEED_BATCH_ATTR, False):
        raise ValueError(
            f"SeedBatch runs VLOGDQN (vlog, vlog-no-oracle) and BaselineDQN (baseline) only: {cls.__name__} has its own "
            "update (gates, a teacher, quantiles, ...) that the batch has not been shown to reproduce; train its seeds as "
            "separate runs."
        )
    for model in models[1:]:
        if type(model) is not cls:
            raise ValueError(f"SeedBatch: every model must be a {cls.__name__}, got a {type(model).__name__}.")
        for name in COMPARED_SETTINGS:
            if getattr(model, name, None) != getattr(lead, name, None):
                raise ValueError(
                    f"SeedBatch: the models' {name} differ ({getattr(lead, name)!r} vs {getattr(model, name)!r})."
                )
        if model.device != lead.device:
            raise ValueError(f"SeedBatch: the models are on different devices ({lead.device} vs {model.device}).")
    shown = {id(layer) for m in lead.policy.modules() if type(m) in BATCHED_CNNS for layer in m.modules()}
    for name, m in lead.policy.named_modules():
        if isinstance(m, CONV_LAYERS) and id(m) not in shown:
            raise ValueError(
                f"SeedBatch runs convolutions only inside MinAtarCNN and MahjongCNN (shown to batch under vmap): this "
                f"policy's {name} is a {type(m).__name__} outside them; use one of those encoders or train its seeds as "
                "separate runs."
            )
    if lead.max_grad_norm is not None:
        raise ValueError(
            f"SeedBatch does not clip gradients (each seed would need its own norm): max_grad_norm={lead.max_grad_norm}; "
            "leave it None (the paper) or train the seeds as separate runs."
        )
    if lead.train_freq.unit != TrainFrequencyUnit.STEP:  # type: ignore[union-attr]
        raise ValueError("SeedBatch needs train_freq in env steps (seeds run in lockstep), not in episodes.")
    if lead.gradient_steps < 1:
        raise ValueError(f"SeedBatch needs gradient_steps >= 1 (seeds run in lockstep), got {lead.gradient_steps}.")
    if lead.n_envs != 1:
        raise ValueError(f"SeedBatch needs one training env per model (its seed's), got n_envs={lead.n_envs}.")
    if lead.run_precision != "fp32" and not allow_bf16:
        raise ValueError(
            "SeedBatch runs fp32 only: precision='bf16' under vmap has not been shown to learn as the single model does; "
            "use precision='fp32'."
        )
    if len(lead.policy.optimizer.param_groups) != 1:
        raise ValueError("SeedBatch needs the policy's optimizer to have one parameter group.")


class SeedStreams:
    """
    Each seed's random streams: NumPy's and torch's global states (and CUDA's on a GPU), one set
    per seed, installed while that seed's work runs (:meth:`active`). Replay sampling, epsilon-greedy,
    the latent noise and a seed's callbacks (evaluation, checkpoints) draw from them as in the seed's
    own run, so a checkpoint's random state is its seed's.

    A block that draws from torch only (the acting noise) can leave NumPy's state alone
    (``active(k, numpy=False)``): reading and setting NumPy's legacy state costs about 60 us each,
    torch's about 1 us.

    :param n: the number of seeds
    :param cuda: also keep the CUDA generator's state per seed
    """

    def __init__(self, n: int, cuda: bool = False) -> None:
        self.cuda = cuda and th.cuda.is_available()
        self.numpy_states: list[Any] = [None] * n
        self.torch_states: list[tuple[th.Tensor, th.Tensor | None] | None] = [None] * n

    def _get_torch(self) -> tuple[th.Tensor, th.Tensor | None]:
        return th.get_rng_state(), th.cuda.get_rng_state() if self.cuda else None

    def capture(self, k: int) -> None:
        """Make the current global random states seed ``k``'s."""
        self.numpy_states[k] = np.random.get_state()
        self.torch_states[k] = self._get_torch()

    @contextlib.contextmanager
    def active(self, k: int, numpy: bool = True) -> Iterator[None]:
        """
        Run the block with seed ``k``'s random states; they are kept for its next block.

        :param numpy: also NumPy's (``False``: for a block that draws from torch only; NumPy's
            global state is then left as it is, and a NumPy draw in the block would not be seed ``k``'s)
        """
        torch_state = self.torch_states[k]
        if torch_state is None:
            raise RuntimeError(f"SeedStreams: seed {k}'s random state was never captured.")
        if numpy:
            np.random.set_state(self.numpy_states[k])
        th.set_rng_state(torch_state[0])
        if self.cuda:
            th.cuda.set_rng_state(torch_state[1])  # type: ignore[arg-type]
        try:
            yield
        finally:
            if numpy:
                self.numpy_states[k] = np.random.get_state()
            self.torch_states[k] = self._get_torch()


class _StepModule(nn.Module):
    """The parameters one gradient step reads (the policy, VLOG's beta) and the model's own loss as ``forward``."""

    def __init__(self, model: GuidedDQNBase) -> None:
        super().__init__()
        self.policy = model.policy
        beta = getattr(model, "beta_coef", None)
        if isinstance(beta, AdaptiveBeta):
            self.beta_coef = beta
        object.__setattr__(self, "algorithm", model)  # not a submodule

    def forward(self, data: OracleReplayBufferSamples) -> tuple[th.Tensor, th.Tensor, dict[str, th.Tensor]]:
        loss, q_loss, terms = self.algorithm.step_losses(data)  # type: ignore[operator,union-attr]
        return loss, q_loss, terms.logs


def _clone_views(module: nn.Module, state_dict: dict[str, Any], prefix: str, local_metadata: Any) -> None:
    """A model's parameters are views of the stacked tensors: save each alone, not the K-seed storage."""
    for key, value in state_dict.items():
        if isinstance(value, th.Tensor):
            state_dict[key] = value.clone()


def _stack_tree(trees: Sequence[Any]) -> Any:
    """The K trees (minibatches, observations, noise) as one, each tensor stacked on a new first dim (None stays None)."""
    return tree_map(lambda *leaves: None if leaves[0] is None else th.stack(leaves), *trees)


class SeedBatch:
    """
    K models of one value method trained as one batched computation (see the module docstring).

    The models must be built alike (same class and settings, one env each, seeded as their own
    runs); a model loaded from a checkpoint brings its parameters, optimizer and beta states, which
    the batch stacks. After :meth:`learn`, each model holds its seed's result: save it as usual
    (its optimizer state is written into its own optimizer when saved); to train one seed on
    alone, load its saved file rather than calling ``learn`` on the batched model.

    :param models: the K models
    :param streams: each seed's random states (default: the global states now, for every seed;
        :func:`~sb3_vlog.experiments.runner.run_seed_batch` captures each right after its model is built)
    :param allow_bf16: train models with ``precision="bf16"`` (measurements only, see :func:`check_seed_batch`)
    """

    def __init__(
        self,
        models: Sequence[GuidedDQNBase],
        streams: SeedStreams | None = None,
        allow_bf16: bool = False,
    ) -> None:
        check_seed_batch(models, allow_bf16=allow_bf16)
        self.models = list(models)
        self.n_seeds = len(self.models)
        self.lead = self.models[0]
        if streams is None:
            streams = SeedStreams(self.n_seeds, cuda=self.lead.device.type == "cuda")
            for k in range(self.n_seeds):
                streams.capture(k)
        self.streams = streams
        self._module = _StepModule(self.lead)
        modules = [_StepModule(m) for m in self.models]
        params, buffers = stack_module_state(modules)  # type: ignore[arg-type]
        if buffers:
            raise ValueError(f"SeedBatch: the policy has buffers ({sorted(buffers)}), which it does not stack.")
        # leaves of their own (nn.Parameter: a module attribute can hold one, as beta's log_beta below)
        self.params: dict[str, th.Tensor] = {
            name: nn.Parameter(t.detach(), requires_grad=t.requires_grad) for name, t in params.items()
        }
        for k, module in enumerate(modules):
            own = dict(module.named_parameters())
            for name, stacked in self.params.items():
                own[name].data = stacked.detach()[k]  # a view: the model reads and saves its seed's slice
        for model in self.models:
            model.policy.register_state_dict_post_hook(_clone_views)
        self.policy_params = {n[len("policy.") :]: p for n, p in self.params.items() if n.startswith("policy.")}
        self._train_noise: list[tuple[int, ...]] | None = None
        self._act_noise: list[tuple[int, ...]] | None = None
        self._setup_optimizer()
        self._setup_beta()

    # ------------------------------------------------------------------ setup
    def _names_of(self, model: GuidedDQNBase, prefix: str) -> dict[int, str]:
        module = model.policy if prefix == "policy." else model.beta_coef  # type: ignore[attr-defined]
        return {id(p): prefix + name for name, p in module.named_parameters()}

    def _stack_optimizer(self, optimizers: Sequence[th.optim.Optimizer], prefix: str) -> th.optim.Optimizer:
        """One optimizer of the models' class and settings over the stacked tensors, with their stacked states."""
        lead = optimizers[0]
        names = self._names_of(self.lead, prefix)
        order = [names[id(p)] for p in lead.param_groups[0]["params"]]
        stacked = type(lead)([self.params[n] for n in order], **lead.defaults)
        for n, k_params in zip(order, zip(*(opt.param_groups[0]["params"] for opt in optimizers), strict=True), strict=True):
            states = [opt.state.get(p) for opt, p in zip(optimizers, k_params, strict=True)]
            if all(s is None or not s for s in states):
                continue
            if any(s is None or not s for s in states):
                raise ValueError("SeedBatch: some models' optimizers have stepped and others not; build them alike.")
            state: dict[str, Any] = {}
            for key, value in states[0].items():  # type: ignore[union-attr]
                if key == "step":
                    if len({float(s["step"]) for s in states}) != 1:  # type: ignore[index]
                        raise ValueError("SeedBatch: the models' optimizers are at different steps; build them alike.")
                    state[key] = value.clone() if isinstance(value, th.Tensor) else value
                else:
                    state[key] = th.stack([s[key] for s in states])  # type: ignore[index]
            stacked.state[self.params[n]] = state
        for k, opt in enumerate(optimizers):
            opt.register_state_dict_pre_hook(self._optimizer_writer(stacked, opt, order, k))
        return stacked

    def _optimizer_writer(self, stacked: th.optim.Optimizer, own: th.optim.Optimizer, order: list[str], k: int) -> Any:
        """A hook that writes seed ``k``'s slice of the stacked optimizer state into its own optimizer before it is saved."""

        def write(_: th.optim.Optimizer) -> None:
            for n, p in zip(order, own.param_groups[0]["params"], strict=True):
                state = stacked.state.get(self.params[n])
                if state:
                    own.state[p] = {
                        key: (value.clone() if key == "step" else value[k].clone()) if isinstance(value, th.Tensor) else value
                        for key, value in state.items()
                    }
            own.param_groups[0]["lr"] = stacked.param_groups[0]["lr"]

        return write

    def _setup_optimizer(self) -> None:
        self.optimizer = self._stack_optimizer([m.policy.optimizer for m in self.models], "policy.")

    def _setup_beta(self) -> None:
        """VLOG: the K betas as one (K,) ``log_beta`` of an :class:`~sb3_vlog.common.latent.AdaptiveBeta` (Eq. 3)."""
        self.beta: AdaptiveBeta | None = None
        lead_beta = getattr(self.lead, "beta_coef", None)
        if not isinstance(lead_beta, AdaptiveBeta):
            return
        for model in self.models:
            model.beta_coef.register_state_dict_post_hook(_clone_views)  # type: ignore[attr-defined]
        beta = AdaptiveBeta(1.0, lead_beta.target_kl, device=self.lead.device)
        beta.log_beta = self.params["beta_coef.log_beta"]  # type: ignore[assignment]
        beta.optimizer = None
        if lead_beta.optimizer is not None:
            beta.optimizer = self._stack_optimizer([m.beta_coef.optimizer for m in self.models], "beta_coef.")  # type: ignore[attr-defined]
        self.beta = beta

    # ------------------------------------------------------- batched calls
    def _call(self, module: nn.Module, prefix: str, params: dict[str, th.Tensor], args: tuple[Any, ...]) -> Any:
        """``module(*args)`` of the lead model with the (per-seed, under vmap) stacked ``params``."""
        own = params if not prefix else {n[len(prefix) :]: t for n, t in params.items() if n.startswith(prefix)}
        return functional_call(module, own, args)

    # --------------------------------------------------------------- the step
    def step(
        self, batches: Sequence[OracleReplayBufferSamples], noise: Sequence[Sequence[th.Tensor]] | None = None
    ) -> tuple[th.Tensor, th.Tensor, dict[str, th.Tensor]]:
        """
        One gradient step of every seed: seed ``k`` on ``batches[k]`` with the latent noise
        ``noise[k]`` (one tensor per ``rsample`` call of its step, in order; ``None`` for a method
        without sampling): the model's :meth:`~sb3_vlog.common.base.GuidedDQNBase.step_losses`
        under ``vmap``, one backward pass, one step of the stacked optimizer, then VLOG's beta step.

        :return: ``(loss, q_loss, logs)``, each entry a (K,) tensor without gradient
        """
        if len(batches) != self.n_seeds:
            raise ValueError(f"SeedBatch.step needs {self.n_seeds} minibatches, one per seed, got {len(batches)}.")
        data = _stack_tree(batches)
        draws = [_stack_tree([list(n) for n in noise])] if noise is not None and len(noise[0]) else []

        def seed_loss(params: dict[str, th.Tensor], data: OracleReplayBufferSamples, *eps: list[th.Tensor]) -> Any:
            with latent_noise(replayed_noise(list(eps[0]) if eps else [])):
                return self._call(self._module, "", params, (data,))

        data_dims = tree_map(lambda x: None if x is None else 0, data)  # e.g. no next-state masks: None
        loss, q_loss, logs = vmap(seed_loss, in_dims=(0, data_dims, *([0] * len(draws))))(self.params, data, *draws)
        self.optimizer.zero_grad(set_to_none=True)
        loss.sum().backward()  # the seeds' losses share no parameter: each slice gets its own gradient
        self.optimizer.step()
        if self.beta is not None:
            self.beta.update(logs["kl"])  # Eq. 3, the K betas elementwise
        return loss.detach(), q_loss.detach(), {k: v.detach() for k, v in logs.items()}

    def _noise_shapes(self, run: Any) -> list[tuple[int, ...]]:
        """The shapes of the ``rsample`` calls of ``run()`` (run once on the lead model, its random states put back)."""
        shapes: list[tuple[int, ...]] = []
        np_state, th_state = np.random.get_state(), th.get_rng_state()
        with th.no_grad(), latent_noise(recorded_noise(shapes)):
            run()
        np.random.set_state(np_state)
        th.set_rng_state(th_state)
        return shapes

    def _draw(self, shapes: list[tuple[int, ...]]) -> list[th.Tensor]:
        return [th.randn(shape, device=self.lead.device) for shape in shapes]

    def sample(self, k: int, gradient_steps: int, batch_size: int) -> list[tuple[OracleReplayBufferSamples, list[th.Tensor]]]:
        """
        Seed ``k``'s minibatches and latent noise for ``gradient_steps`` steps, drawn from its replay
        buffer and its current random state (call it inside ``streams.active(k)``), in the order its
        own ``train()`` draws them.
        """
        model = self.models[k]
        drawn: list[tuple[OracleReplayBufferSamples, list[th.Tensor]]] = []
        for _ in range(gradient_steps):
            data: OracleReplayBufferSamples = model.replay_buffer.sample(batch_size, env=model._vec_normalize_env)  # type: ignore[assignment,union-attr]
            if self._train_noise is None:
                self._train_noise = self._noise_shapes(lambda d=data: self.lead.step_losses(d))
            drawn.append((data, self._draw(self._train_noise)))
        return drawn

    def train_on(self, samples: Sequence[Sequence[tuple[OracleReplayBufferSamples, list[th.Tensor]]]]) -> None:
        """
        The batched gradient steps on ``samples[k]`` (from :meth:`sample`) of every seed, as each
        model's ``train()`` would run them: learning-rate schedule, :meth:`step` per gradient step,
        the step counter and the means logged to each model's logger and ``last_train_stats``.
        """
        for model in self.models:
            model.policy.set_training_mode(True)
            model._update_learning_rate(model._optimizers())
        self.optimizer.param_groups[0]["lr"] = self.lead.policy.optimizer.param_groups[0]["lr"]
        if self.beta is not None and self.beta.optimizer is not None:
            self.beta.optimizer.param_groups[0]["lr"] = self.lead.beta_coef.optimizer.param_groups[0]["lr"]  # type: ignore[attr-defined]
        gradient_steps = len(samples[0])
        logs: dict[str, list[th.Tensor]] = {}
        for i in range(gradient_steps):
            loss, q_loss, step_logs = self.step([s[i][0] for s in samples], [s[i][1] for s in samples])
            for name, value in {"loss": loss, "q_loss": q_loss, **step_logs}.items():
                logs.setdefault(name, []).append(value)
        for k, model in enumerate(self.models):
            model._n_updates += gradient_steps
            model.logger.record("train/n_updates", model._n_updates, exclude="tensorboard")
            model._record_means({name: [v[k] for v in values] for name, values in logs.items()})

    def train(self, gradient_steps: int, batch_size: int) -> None:
        """``gradient_steps`` batched gradient steps, each seed sampling its replay buffer with its own stream."""
        samples = []
        for k in range(self.n_seeds):
            with self.streams.active(k):
                samples.append(self.sample(k, gradient_steps, batch_size))
        self.train_on(samples)

    # ----------------------------------------------------------------- acting
    def acting_noise(self, deterministic: bool = False) -> list[th.Tensor]:
        """The latent noise of one acting step of the current seed (call it inside ``streams.active(k)``)."""
        if self._act_noise is None:
            obs, _ = self.lead.policy.obs_to_tensor(self.lead.policy.acting_observation(self.lead._last_obs))  # type: ignore[arg-type]
            self._act_noise = self._noise_shapes(lambda: self.lead.policy._predict(obs, deterministic=deterministic))
        return self._draw(self._act_noise)

    def greedy_actions(
        self, noise: Sequence[Sequence[th.Tensor]] | None = None, deterministic: bool = False
    ) -> list[np.ndarray]:
        """
        The greedy action of every seed on its env's current observation, in one batched forward
        pass (VLOG: ``z ~ p(z|x)`` with ``noise[k]`` from :meth:`acting_noise`, or the
        deterministic latent with ``deterministic=True``), masked by each env's action mask.
        """
        observations = []
        for model in self.models:
            obs, _ = model.policy.obs_to_tensor(model.policy.acting_observation(model._last_obs))  # type: ignore[arg-type]
            observations.append(obs)
        masks_list = [m._current_action_masks() for m in self.models]
        masks = None
        if all(m is not None for m in masks_list):
            masks = th.as_tensor(np.stack(masks_list), device=self.lead.device)  # type: ignore[arg-type]
        draws = [_stack_tree([list(n) for n in noise])] if noise is not None and len(noise[0]) else []

        def seed_act(params: dict[str, th.Tensor], obs: dict[str, th.Tensor], mask: Any, *eps: list[th.Tensor]) -> th.Tensor:
            with latent_noise(replayed_noise(list(eps[0]) if eps else [])):
                return self._call(self.lead.policy, "policy.", params, (obs, deterministic, mask))

        for model in self.models:
            model.policy.set_training_mode(False)
        with th.no_grad():
            actions = vmap(seed_act, in_dims=(0, 0, None if masks is None else 0, *([0] * len(draws))))(
                self.params, _stack_tree(observations), masks, *draws
            )
        return list(actions.cpu().numpy())

    # ------------------------------------------------------------- learning
    def learn(
        self,
        total_timesteps: int,
        callbacks: Sequence[BaseCallback | None] | None = None,
        log_interval: int = 4,
        tb_log_name: str = "run",
        reset_num_timesteps: bool = True,
    ) -> SeedBatch:
        """
        Train every seed for ``total_timesteps`` env steps, in lockstep, as K ``model.learn`` calls
        would: per env step one batched greedy pass, each seed's epsilon-greedy or random warm-up
        action, env step, callbacks, replay storage and ``_on_step`` (target update, epsilon);
        every ``train_freq`` steps past ``learning_starts`` the batched gradient steps. Each seed
        draws from its own stream in the order of its own run (acting noise, epsilon, callbacks,
        replay sampling, training noise).

        :param total_timesteps: env steps per seed
        :param callbacks: one callback (or None) per seed
        :param log_interval: episodes between log dumps, per seed (SB3's)
        :param tb_log_name: TensorBoard run name
        :param reset_num_timesteps: start the step counters afresh (``False``: go on, e.g. after a resume)
        :return: self
        """
        given = list(callbacks) if callbacks is not None else [None] * self.n_seeds
        if len(given) != self.n_seeds:
            raise ValueError(f"SeedBatch.learn needs one callback per seed ({self.n_seeds}), got {len(given)}.")
        lead = self.lead
        with flush_subnormals(lead.flush_denormal):
            ready: list[BaseCallback] = []
            total = total_timesteps
            for k, model in enumerate(self.models):
                with self.streams.active(k):
                    total, callback = model._setup_learn(total_timesteps, given[k], reset_num_timesteps, tb_log_name, False)
                    callback.on_training_start(locals(), globals())
                    ready.append(callback)
            while lead.num_timesteps < total:
                samples = self._rollout(ready, total, log_interval)
                if samples is None:
                    break
                if samples:
                    self.train_on(samples)
            for k, callback in enumerate(ready):
                with self.streams.active(k):
                    callback.on_training_end()
        return self

    def _rollout(
        self, callbacks: list[BaseCallback], total: int, log_interval: int | None
    ) -> list[list[tuple[OracleReplayBufferSamples, list[th.Tensor]]]] | None:
        """
        One rollout of ``train_freq`` env steps of every seed (SB3's ``collect_rollouts``), and the
        minibatches of the gradient steps that follow it (``[]``: none yet); None when a callback stopped.
        """
        lead = self.lead
        n_steps = lead.train_freq.frequency  # type: ignore[union-attr]  # a TrainFreq once the model is set up
        samples: list[list[tuple[OracleReplayBufferSamples, list[th.Tensor]]]] = []
        for step in range(n_steps):
            acting = lead.num_timesteps >= lead.learning_starts
            noise: list[list[th.Tensor]] = []
            for k, (model, callback) in enumerate(zip(self.models, callbacks, strict=True)):
                if step == 0:
                    with self.streams.active(k):
                        model.policy.set_training_mode(False)
                        callback.on_rollout_start()  # a checkpoint is written here, after the previous gradient steps
                        if acting:
                            noise.append(self.acting_noise())
                elif acting and self._act_noise == []:  # nothing to draw (the Baseline)
                    noise.append([])
                elif acting:
                    with self.streams.active(k, numpy=False):  # the latent noise: torch's stream only
                        noise.append(self.acting_noise())
            greedy = self.greedy_actions(noise) if acting else None
            stopped = False
            for k, (model, callback) in enumerate(zip(self.models, callbacks, strict=True)):
                with self.streams.active(k):
                    if greedy is None:
                        actions, buffer_actions = model._sample_action(model.learning_starts, None, 1)
                    else:
                        actions = model.explore(greedy[k].reshape(1), model._current_action_masks())
                        buffer_actions = actions
                    assert model.env is not None
                    new_obs, rewards, dones, infos = model.env.step(actions)
                    model.num_timesteps += 1
                    callback.update_locals(
                        dict(
                            actions=actions,
                            buffer_actions=buffer_actions,
                            new_obs=new_obs,
                            rewards=rewards,
                            dones=dones,
                            infos=infos,
                        )
                    )
                    if not callback.on_step():
                        stopped = True
                        continue
                    model._update_info_buffer(infos, dones)
                    model._store_transition(model.replay_buffer, buffer_actions, new_obs, rewards, dones, infos)  # type: ignore[arg-type]
                    model._update_current_progress_remaining(model.num_timesteps, total)
                    model._on_step()
                    for done in dones:
                        if done:
                            model._episode_num += 1
                            if log_interval is not None and model._episode_num % log_interval == 0:
                                model.dump_logs()
                    if step == n_steps - 1:
                        callback.on_rollout_end()
                        if model.num_timesteps > 0 and model.num_timesteps > model.learning_starts:
                            samples.append(self.sample(k, model.gradient_steps, model.batch_size))
            if stopped:
                return None
        return samples


__all__ = ["COMPARED_SETTINGS", "SEED_BATCH_ATTR", "SeedBatch", "SeedStreams", "check_seed_batch"]
