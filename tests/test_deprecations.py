"""Renamed public names keep working for one release, each with a DeprecationWarning."""

import importlib
import sys

import pytest

RENAMED = [
    ("sb3_vlog.common.base", "OracleDQNBase", "GuidedDQNBase"),
    ("sb3_vlog.common.policies", "OracleQPolicy", "GuidedQPolicy"),
    ("sb3_vlog.common.policies", "OracleQNetwork", "GuidedQNetwork"),
    ("sb3_vlog.envs", "MahjongEnv", "SingleSeatMahjongEnv"),
    ("sb3_vlog.envs.mahjong", "MahjongEnv", "SingleSeatMahjongEnv"),
    ("sb3_vlog.offline", "load_player", "load_arena_player"),
    ("sb3_vlog.offline.models", "load_player", "load_arena_player"),
    ("sb3_vlog.mahjong", "load_player", "make_player"),
    ("sb3_vlog.mahjong.arena", "load_player", "make_player"),
]


@pytest.mark.parametrize(("module", "old", "new"), RENAMED)
def test_old_name_warns_and_is_the_new_object(module: str, old: str, new: str) -> None:
    if module.startswith("sb3_vlog.mahjong"):
        pytest.importorskip("pymahjong")
    mod = importlib.import_module(module)
    with pytest.warns(DeprecationWarning, match=rf"{module}\.{old} is deprecated.*use {module}\.{new}"):
        value = getattr(mod, old)
    assert value is getattr(mod, new)


def test_from_import_of_an_old_name_warns() -> None:
    with pytest.warns(DeprecationWarning, match="GuidedDQNBase"):
        from sb3_vlog.common.base import OracleDQNBase  # noqa: F401


def test_an_unknown_name_is_still_an_attribute_error() -> None:
    mod = importlib.import_module("sb3_vlog.common.base")
    with pytest.raises(AttributeError, match="NoSuchName"):
        mod.NoSuchName  # noqa: B018


def test_old_module_of_the_seeded_table_warns_and_reexports() -> None:
    pytest.importorskip("pymahjong")
    from sb3_vlog.envs.mahjong_table import SeededMahjongEnv

    sys.modules.pop("sb3_vlog.mahjong.env", None)
    with pytest.warns(DeprecationWarning, match="sb3_vlog.envs.mahjong_table"):
        old = importlib.import_module("sb3_vlog.mahjong.env")
    assert old.SeededMahjongEnv is SeededMahjongEnv


@pytest.mark.parametrize(
    ("old_module", "name", "new_module"),
    [
        ("sb3_vlog.baseline.policies", "OraclePolicy", "sb3_vlog.oracle_dqn.policies"),
        ("sb3_vlog.baseline.policies", "SuphxPolicy", "sb3_vlog.suphx.policies"),
        ("sb3_vlog.baseline", "OraclePolicy", "sb3_vlog.oracle_dqn.policies"),
        ("sb3_vlog.baseline", "SuphxPolicy", "sb3_vlog.suphx.policies"),
    ],
)
def test_policies_moved_to_their_methods_warn(old_module: str, name: str, new_module: str) -> None:
    new = getattr(importlib.import_module(new_module), name)
    with pytest.warns(DeprecationWarning, match=rf"use {new_module}\.{name}"):
        assert getattr(importlib.import_module(old_module), name) is new
