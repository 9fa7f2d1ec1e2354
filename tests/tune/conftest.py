"""Shared pieces of the study tests: tiny beta studies on the oracle-hint bandit, and the three kinds of storage."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import optuna
import pytest

from sb3_vlog.tune.envs import TOY_ENV_ID

POSTGRES_ENV = "SB3_VLOG_TEST_POSTGRES_URL"

# a run of a few seconds: 200 env steps, learning after 50, a 16-unit network, 2 evaluations of 5 episodes
TINY_HP = [
    "learning_starts=50",
    "train_freq=1",
    "learning_rate=1e-3",
    "batch_size=16",
    "policy_kwargs.hidden_size=16",
]
TINY_STEPS = 200
TINY_EVAL = ["--eval-freq", "100", "--eval-episodes", "5"]


def postgres_url() -> str:
    """The test server's URL, or skip saying how to get one."""
    url = os.environ.get(POSTGRES_ENV)
    if not url:
        pytest.skip(f"{POSTGRES_ENV} is not set: no PostgreSQL server to test against (`source .ci/postgres.sh` starts one)")
    try:
        import sqlalchemy

        from sb3_vlog.tune.storage import postgres_driver_url

        with sqlalchemy.create_engine(postgres_driver_url(url)).connect():
            pass
    except Exception as err:  # unreachable server: skip with the reason
        pytest.skip(f"the PostgreSQL server at {POSTGRES_ENV} is not reachable: {err}")
    return url


def storage_url(kind: str, tmp_path: Path) -> str:
    if kind == "sqlite":
        return f"sqlite:///{tmp_path / 'studies.db'}"
    if kind == "journal":
        return f"journal:///{tmp_path / 'studies.log'}"
    if kind == "postgres":
        return postgres_url()
    raise ValueError(kind)


@pytest.fixture
def study_name(request: pytest.FixtureRequest) -> Iterator[str]:
    """A fresh study name (the PostgreSQL database outlives a test); the study is deleted afterwards there."""
    name = f"test-{uuid.uuid4().hex[:10]}"
    yield name
    url = os.environ.get(POSTGRES_ENV)
    if url:
        from sb3_vlog.tune.storage import postgres_driver_url

        with contextlib.suppress(Exception):  # not every test made a study there
            optuna.delete_study(study_name=name, storage=postgres_driver_url(url))


def beta_cli(storage: str, name: str, *extra: str, heartbeat: int = 1, grace: int = 3) -> list[str]:
    """``sb3-vlog study beta`` arguments of a tiny study on the bandit."""
    return [
        "study",
        "beta",
        "--env",
        TOY_ENV_ID,
        "--steps",
        str(TINY_STEPS),
        "--seeds",
        "0",
        *TINY_EVAL,
        "--hp",
        *TINY_HP,
        "--storage",
        storage,
        "--study-name",
        name,
        "--heartbeat-interval",
        str(heartbeat),
        "--grace-period",
        str(grace),
        *extra,
    ]


def spawn(args: list[str], log: Path) -> subprocess.Popen:
    """Run ``sb3-vlog ARGS`` in a new process, output to ``log``."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    handle = log.open("w")
    return subprocess.Popen(
        [sys.executable, "-m", "sb3_vlog.commands", *args], stdout=handle, stderr=subprocess.STDOUT, env=env
    )
