"""Studies check their settings once, before any trial (exit 2, one line, no study created); storage errors are
one line; `study show` creates nothing; workers import only sb3_vlog's modules unless --trust-module."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import optuna
import pytest

from sb3_vlog.commands import main
from sb3_vlog.tune.storage import make_storage
from sb3_vlog.tune.study import BetaStudyConfig, open_study

from .conftest import TINY_HP, TINY_STEPS, beta_cli

TOY = "sb3_vlog/OracleHintBandit-v0"


def _errors(capsys: pytest.CaptureFixture[str]) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if "error:" in line]


def _studies(url: str) -> list[str]:
    return [s.study_name for s in optuna.get_all_study_summaries(make_storage(url, None, None))]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"--env": "sb3_vlog/OracleHintBandit-v9"}, "is not a registered Gymnasium env id"),
        ({"--env": "NoSuchEnv-v0"}, "is not a registered Gymnasium env id"),
        ({"--hp": ["learning_rat=1e-3"]}, "unexpected keyword argument 'learning_rat'"),
        ({"--hp": ["policy_kwargs.hiden_size=16"]}, "unexpected keyword argument 'hiden_size'"),
        ({"--hp": ["batch_size=abc"]}, "batch_size must be an integer >= 1, got 'abc'"),
        ({"--hp": ["gamma=1.5"]}, r"gamma must be in \[0, 1\]"),
        ({"--hp": ["beta_init=0"]}, "beta_init must be finite and > 0"),
        ({"--env-kwargs": ["n_contexts=-1"]}, "does not build"),
    ],
)
@pytest.mark.parametrize("kind", ["beta", "search"])
def test_bad_settings_exit_2_before_any_trial(
    kind: str, change: dict, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    url = f"sqlite:///{tmp_path / 's.db'}"
    args = {"--env": TOY, "--steps": str(TINY_STEPS), "--hp": list(TINY_HP), "--env-kwargs": []} | change
    argv = ["study", kind, "--storage", url, "--study-name", "bad", "--max-trials", "1"]
    for flag, value in args.items():
        argv += [flag, *value] if isinstance(value, list) else [flag, value]
    assert main(argv) == 2
    errors = _errors(capsys)
    assert len(errors) == 1 and errors[0].startswith(f"sb3-vlog study {kind}: error:")
    assert re.search(message, errors[0]), errors[0]
    assert _studies(url) == []  # the name is not bound to the bad settings


def test_show_and_plot_never_create_a_storage(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for url, file in (
        (f"sqlite:///{tmp_path / 'none.db'}", tmp_path / "none.db"),
        (f"journal:///{tmp_path / 'none.log'}", tmp_path / "none.log"),
        (str(tmp_path / "plain.db"), tmp_path / "plain.db"),
    ):
        for command in ("show", "plot"):
            assert main(["study", command, "--storage", url, "--study-name", "x"]) == 2
            errors = _errors(capsys)
            assert len(errors) == 1 and "no study storage at" in errors[0] and "does not create one" in errors[0]
            assert not file.exists()


def test_storage_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    junk = tmp_path / "junk.db"
    junk.write_bytes(b"this is not a database" * 100)
    assert main(["study", "show", "--storage", f"sqlite:///{junk}", "--study-name", "x"]) == 2
    errors = _errors(capsys)
    assert len(errors) == 1 and "cannot be used" in errors[0] and "not a database" in errors[0]
    assert "Traceback" not in capsys.readouterr().err


@pytest.fixture()
def evil_module(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """A module that records being imported (it stands for code planted by whoever can write the study)."""
    name = f"planted_{tmp_path.name.replace('-', '_')}"
    (tmp_path / f"{name}.py").write_text("import builtins\nbuiltins.PLANTED_IMPORTED = True\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, name, raising=False)
    import builtins

    monkeypatch.setattr(builtins, "PLANTED_IMPORTED", False, raising=False)
    return name


def test_workers_import_only_trusted_modules(evil_module: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import builtins

    url = f"sqlite:///{tmp_path / 's.db'}"
    config = BetaStudyConfig(
        env_id=TOY,
        steps=TINY_STEPS,
        seeds=[0],
        hyperparams=list(TINY_HP),
        betas=[1e-2],
        target_kls=[],
        env_modules=[evil_module],
    )
    open_study(make_storage(url, None, None), "shared", config, "beta")  # as written by someone else
    join = ["study", "beta", "--storage", url, "--study-name", "shared", "--max-trials", "0"]
    assert main(join) == 2
    errors = _errors(capsys)
    assert len(errors) == 1 and f"--trust-module {evil_module}" in errors[0] and "env_modules" in errors[0]
    assert builtins.PLANTED_IMPORTED is False  # type: ignore[attr-defined]
    assert main([*join, "--trust-module", evil_module]) == 0
    assert builtins.PLANTED_IMPORTED is True  # type: ignore[attr-defined]


def test_an_env_id_naming_a_module_needs_trust(evil_module: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import builtins

    url = f"sqlite:///{tmp_path / 's.db'}"
    args = beta_cli(url, "x", "--betas", "0.01", "--target-kls")
    args[args.index("--env") + 1] = f"{evil_module}:Bandit-v0"
    assert main(args) == 2
    assert "--trust-module" in _errors(capsys)[0] and builtins.PLANTED_IMPORTED is False  # type: ignore[attr-defined]
