"""The old spellings still work for one release, and say so: module paths (DeprecationWarning) and option names (stderr)."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

from sb3_vlog.commands import build_parser

OLD_MODULES = {
    "sb3_vlog.cli": ("sb3_vlog.commands", "main"),
    "sb3_vlog.cli_errors": ("sb3_vlog.commands.errors", "run_command"),
    "sb3_vlog.experiments.cli": ("sb3_vlog.commands.train", "register"),
    "sb3_vlog.mahjong.cli": ("sb3_vlog.commands.mahjong", "SUBCOMMANDS"),
    "sb3_vlog.tune.cli": ("sb3_vlog.commands.study", "register"),
}


@pytest.mark.parametrize("old", sorted(OLD_MODULES))
def test_old_module_paths_warn_and_forward(old: str, monkeypatch: pytest.MonkeyPatch) -> None:
    new, name = OLD_MODULES[old]
    monkeypatch.delitem(sys.modules, old, raising=False)
    with pytest.warns(DeprecationWarning, match=f"{old} is deprecated.*use {new}"):
        module = importlib.import_module(old)
    assert getattr(module, name) is getattr(importlib.import_module(new), name)
    assert name in dir(module)
    with pytest.raises(AttributeError):
        module.no_such_name  # noqa: B018


def test_python_m_old_path_still_runs() -> None:
    from sb3_vlog.version import __version__

    out = subprocess.run([sys.executable, "-m", "sb3_vlog.cli", "--version"], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == f"sb3-vlog {__version__}"


STUDY = ["--study-name", "s"]

# (command line before the old option, old option and its value, attribute, expected value); `train` and
# `mahjong` already used the new spellings (--threads, --no-progress, --eval-episodes)
OLD_OPTIONS = [
    (["study", "beta", *STUDY], ["--torch-threads", "2"], "threads", 2),
    (["study", "beta", *STUDY], ["--progress-bar"], "progress", True),
    (["study", "beta", *STUDY], ["--n-eval-episodes", "7"], "n_eval_episodes", 7),
    (["study", "beta", *STUDY], ["--n-trials", "5"], "max_trials", 5),  # it always meant: trials of this worker
    (["study", "search", *STUDY], ["--torch-threads", "2"], "threads", 2),
    (["study", "search", *STUDY], ["--progress-bar"], "progress", True),
    (["study", "search", *STUDY], ["--n-eval-episodes", "7"], "n_eval_episodes", 7),
]


@pytest.mark.parametrize(("before", "old", "dest", "expected"), OLD_OPTIONS, ids=lambda v: str(v))
def test_old_option_spellings_work_hidden_and_warn(
    before: list[str], old: list[str], dest: str, expected: object, capsys: pytest.CaptureFixture[str]
) -> None:
    args = build_parser().parse_args([*before, *old])
    assert getattr(args, dest) == expected
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"warning: {old[0]} is deprecated" in err and "use --" in err
    # the default is the new option's when the old one is not given, and --help does not list the old spelling
    plain = build_parser().parse_args(before)
    assert getattr(plain, dest) != expected
    command = build_parser()
    for word in [w for w in before if not w.startswith("-")][:2]:
        command = next(a for a in command._actions if hasattr(a, "choices") and isinstance(a.choices, dict)).choices[word]
    assert old[0] not in command.format_help()


def test_the_new_spellings_are_the_same_in_every_command() -> None:
    parser = build_parser()
    by_prog = {}
    stack = [parser]
    while stack:
        p = stack.pop()
        by_prog[p.prog] = {s for a in p._actions for s in a.option_strings if a.help != "==SUPPRESS=="}
        stack += [sub for a in p._actions if isinstance(getattr(a, "choices", None), dict) for sub in a.choices.values()]
    for prog in ("sb3-vlog train", "sb3-vlog mahjong train", "sb3-vlog study beta", "sb3-vlog study search"):
        assert {"--threads", "--progress", "--no-progress", "--device"} <= by_prog[prog], prog
        assert not {"--torch-threads", "--progress-bar", "--n-eval-episodes"} & by_prog[prog], prog
    for prog in ("sb3-vlog train", "sb3-vlog study beta", "sb3-vlog study search"):
        assert {"--env", "--eval-episodes", "--algo"} <= by_prog[prog], prog
    assert {"--max-trials"} <= by_prog["sb3-vlog study beta"] & by_prog["sb3-vlog study search"]
    assert "--n-trials" in by_prog["sb3-vlog study search"] and "--n-trials" not in by_prog["sb3-vlog study beta"]
