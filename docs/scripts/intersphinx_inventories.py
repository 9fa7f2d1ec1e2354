"""Write the small Sphinx inventories in ``docs/_intersphinx/`` that let the docs link to other projects.

Usage::

    python docs/scripts/intersphinx_inventories.py           # (re)write docs/_intersphinx/*.inv
    python docs/scripts/intersphinx_inventories.py --check   # exit 1 if a file differs from the table

The docs link to Stable-Baselines3, sb3-contrib, Gymnasium, PyTorch, NumPy, Optuna and Python
through ``sphinx.ext.intersphinx``. Downloading each project's ``objects.inv`` at build time would
make the build need the network, so ``intersphinx_mapping`` in ``docs/conf.py`` names these local
files instead; they hold only the names our docs and docstrings reference (the table below), each
with the page and anchor of that project's published documentation.

Names are those Sphinx looks up, which are not always the name a project documents an object
under: autodoc's ``show-inheritance`` writes a base class by its defining module
(``stable_baselines3.dqn.dqn.DQN``), while SB3 documents it as ``stable_baselines3.dqn.DQN``. Such
entries point at the public anchor. Where a project has no API entry for a class but a guide
section that describes it, the entry points at that section (said in a comment).

A name the build reports as unresolved (``make docs`` is nitpicky) is added here, then the files
are rewritten with this script; ``tests/test_docs.py`` checks that the files match the table.
"""

from __future__ import annotations

import argparse
import sys
import zlib
from dataclasses import dataclass
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "_intersphinx"


@dataclass(frozen=True)
class Project:
    key: str  # the intersphinx_mapping key and the file name
    name: str
    url: str  # the root of the published docs; each entry's location is relative to it
    entries: tuple[tuple[str, str, str], ...]  # (name, domain:role, page#anchor)


SB3 = "stable_baselines3"
SB3_CONTRIB = "sb3_contrib"

PROJECTS: tuple[Project, ...] = (
    Project(
        "stable_baselines3",
        "Stable Baselines3",
        "https://stable-baselines3.readthedocs.io/en/master/",
        (
            (f"{SB3}.dqn.DQN", "py:class", f"modules/dqn.html#{SB3}.dqn.DQN"),
            (f"{SB3}.dqn.dqn.DQN", "py:class", f"modules/dqn.html#{SB3}.dqn.DQN"),
            (f"{SB3}.ppo.PPO", "py:class", f"modules/ppo.html#{SB3}.ppo.PPO"),
            (f"{SB3}.ppo.ppo.PPO", "py:class", f"modules/ppo.html#{SB3}.ppo.PPO"),
            (
                f"{SB3}.common.base_class.BaseAlgorithm",
                "py:class",
                f"modules/base.html#{SB3}.common.base_class.BaseAlgorithm",
            ),
            (
                f"{SB3}.common.on_policy_algorithm.OnPolicyAlgorithm",
                "py:class",
                f"modules/base.html#{SB3}.common.on_policy_algorithm.OnPolicyAlgorithm",
            ),
            (
                f"{SB3}.common.off_policy_algorithm.OffPolicyAlgorithm",
                "py:class",
                f"modules/base.html#{SB3}.common.off_policy_algorithm.OffPolicyAlgorithm",
            ),
            # SB3 documents ActorCriticPolicy without an index entry, under its alias MlpPolicy
            (f"{SB3}.common.policies.ActorCriticPolicy", "py:class", f"modules/ppo.html#{SB3}.ppo.MlpPolicy"),
            (
                f"{SB3}.common.policies.MultiInputActorCriticPolicy",
                "py:class",
                f"modules/ppo.html#{SB3}.ppo.MultiInputPolicy",
            ),
            # no API entries for these base classes: the policy guide's sections describe them
            (f"{SB3}.common.policies.BasePolicy", "py:class", "guide/custom_policy.html#sb3-policy"),
            (f"{SB3}.common.policies.BaseModel", "py:class", "guide/custom_policy.html#sb3-policy"),
            (
                f"{SB3}.common.torch_layers.BaseFeaturesExtractor",
                "py:class",
                "guide/custom_policy.html#custom-feature-extractor",
            ),
            (
                f"{SB3}.common.torch_layers.CombinedExtractor",
                "py:class",
                "guide/custom_policy.html#multiple-inputs-and-dictionary-observations",
            ),
            (
                f"{SB3}.common.callbacks.BaseCallback",
                "py:class",
                f"guide/callbacks.html#{SB3}.common.callbacks.BaseCallback",
            ),
            (
                f"{SB3}.common.callbacks.EvalCallback",
                "py:class",
                f"guide/callbacks.html#{SB3}.common.callbacks.EvalCallback",
            ),
        ),
    ),
    Project(
        "sb3_contrib",
        "Stable Baselines3 - Contrib",
        "https://sb3-contrib.readthedocs.io/en/master/",
        (
            (f"{SB3_CONTRIB}.QRDQN", "py:class", f"modules/qrdqn.html#{SB3_CONTRIB}.qrdqn.QRDQN"),
            (f"{SB3_CONTRIB}.qrdqn.QRDQN", "py:class", f"modules/qrdqn.html#{SB3_CONTRIB}.qrdqn.QRDQN"),
            (f"{SB3_CONTRIB}.MaskablePPO", "py:class", f"modules/ppo_mask.html#{SB3_CONTRIB}.ppo_mask.MaskablePPO"),
            (
                f"{SB3_CONTRIB}.ppo_mask.ppo_mask.MaskablePPO",
                "py:class",
                f"modules/ppo_mask.html#{SB3_CONTRIB}.ppo_mask.MaskablePPO",
            ),
            # documented without an index entry, under its alias MlpPolicy
            (
                f"{SB3_CONTRIB}.common.maskable.policies.MaskableActorCriticPolicy",
                "py:class",
                f"modules/ppo_mask.html#{SB3_CONTRIB}.ppo_mask.MlpPolicy",
            ),
            (
                f"{SB3_CONTRIB}.common.maskable.policies.MaskableMultiInputActorCriticPolicy",
                "py:class",
                f"modules/ppo_mask.html#{SB3_CONTRIB}.ppo_mask.MultiInputPolicy",
            ),
            # no API entries: MaskablePPO's example shows the wrapper and the two helpers
            (f"{SB3_CONTRIB}.common.wrappers.ActionMasker", "py:class", "modules/ppo_mask.html#example"),
            (f"{SB3_CONTRIB}.common.maskable.utils.get_action_masks", "py:function", "modules/ppo_mask.html#example"),
            (f"{SB3_CONTRIB}.common.maskable.utils.is_masking_supported", "py:function", "modules/ppo_mask.html#example"),
        ),
    ),
    Project(
        "gymnasium",
        "Gymnasium",
        "https://gymnasium.farama.org/",
        (
            ("gymnasium.Env", "py:class", "api/env/#gymnasium.Env"),
            ("gymnasium.core.Env", "py:class", "api/env/#gymnasium.Env"),
            ("gymnasium.Env.reset", "py:method", "api/env/#gymnasium.Env.reset"),
            ("gymnasium.Env.step", "py:method", "api/env/#gymnasium.Env.step"),
            ("gymnasium.Wrapper", "py:class", "api/wrappers/#gymnasium.Wrapper"),
            ("gymnasium.core.Wrapper", "py:class", "api/wrappers/#gymnasium.Wrapper"),
            ("gymnasium.spaces.Dict", "py:class", "api/spaces/composite/#gymnasium.spaces.Dict"),
            ("gymnasium.spaces.Box", "py:class", "api/spaces/fundamental/#gymnasium.spaces.Box"),
            ("gymnasium.spaces.Discrete", "py:class", "api/spaces/fundamental/#gymnasium.spaces.Discrete"),
            ("gymnasium.make", "py:function", "api/registry/#gymnasium.make"),
        ),
    ),
    Project(
        "torch",
        "PyTorch",
        "https://pytorch.org/docs/stable/",
        (
            ("torch.nn.Module", "py:class", "generated/torch.nn.Module.html#torch.nn.Module"),
            ("torch.nn.modules.module.Module", "py:class", "generated/torch.nn.Module.html#torch.nn.Module"),
            ("torch.Tensor", "py:class", "tensors.html#torch.Tensor"),
            ("torch.autocast", "py:class", "amp.html#torch.autocast"),
        ),
    ),
    Project(
        "numpy",
        "NumPy",
        "https://numpy.org/doc/stable/",
        (
            ("numpy.ndarray", "py:class", "reference/generated/numpy.ndarray.html#numpy.ndarray"),
            ("numpy.random.Generator", "py:class", "reference/random/generator.html#numpy.random.Generator"),
        ),
    ),
    Project(
        "optuna",
        "Optuna",
        "https://optuna.readthedocs.io/en/stable/",
        (
            ("optuna.TrialPruned", "py:exception", "reference/generated/optuna.TrialPruned.html#optuna.TrialPruned"),
            ("optuna.trial.Trial", "py:class", "reference/generated/optuna.trial.Trial.html#optuna.trial.Trial"),
            ("optuna.study.Study", "py:class", "reference/generated/optuna.study.Study.html#optuna.study.Study"),
            (
                "optuna.storages.JournalStorage",
                "py:class",
                "reference/generated/optuna.storages.JournalStorage.html#optuna.storages.JournalStorage",
            ),
            (
                "optuna.storages.journal._storage.JournalStorage",
                "py:class",
                "reference/generated/optuna.storages.JournalStorage.html#optuna.storages.JournalStorage",
            ),
        ),
    ),
    Project(
        "python",
        "Python",
        "https://docs.python.org/3/",
        (
            ("enum.Enum", "py:class", "library/enum.html#enum.Enum"),
            ("enum.IntEnum", "py:class", "library/enum.html#enum.IntEnum"),
        ),
    ),
)


def inventory_bytes(project: Project) -> bytes:
    """The project's entries in Sphinx's inventory format, version 2 (a text header, zlib-compressed lines)."""
    header = (
        "# Sphinx inventory version 2\n"
        f"# Project: {project.name}\n"
        "# Version: \n"
        "# The remainder of this file is compressed using zlib.\n"
    )
    lines = []
    for name, role, location in sorted(project.entries):
        if location.endswith(name):  # the format's shorthand: '$' at the end stands for the name
            location = location[: -len(name)] + "$"
        lines.append(f"{name} {role} 1 {location} -\n")
    return header.encode() + zlib.compress("".join(lines).encode(), 9)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="compare the files with the table, write nothing")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    stale = []
    for project in PROJECTS:
        path = args.out / f"{project.key}.inv"
        data = inventory_bytes(project)
        if args.check:
            if not path.exists() or path.read_bytes() != data:
                stale.append(path)
            continue
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        print(f"{path}: {len(project.entries)} entries")
    if stale:
        print("out of date (run python docs/scripts/intersphinx_inventories.py):", *map(str, stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
