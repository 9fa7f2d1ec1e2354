"""The promises the docs must keep making: model files can run code, and the input-scale contract."""

from __future__ import annotations

import re
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _text(page: str) -> str:
    return re.sub(r"\s+", " ", (DOCS / page).read_text(encoding="utf-8"))


def test_model_zips_are_said_to_run_code_on_load() -> None:
    vlog = _text("modules/vlog.md")
    assert "run code when they are loaded" in vlog and "Load only files you trust" in vlog
    assert "--trust-module" in vlog and "trusted_modules" in vlog
    mahjong = _text("mahjong.md")
    assert "trusted_modules" in mahjong and "load only files you trust" in mahjong.lower()
    study = _text("guide/beta_study.md")
    assert "--trust-module" in study and "run code" in study


def test_the_input_scale_contract_is_stated() -> None:
    page = _text("guide/oracle_ready.md")
    section = page.split("## Input scale", 1)[1].split(" ## ", 1)[0]
    assert "unit scale" in section and "not rescaled" in section
    assert "[-20, 2]" in section  # the bounded log-sigma, as sb3_vlog.common.latent bounds it
    assert "FloatingPointError" in section and "VecCheckNan" in section


def test_the_documented_bounds_are_the_code_s() -> None:
    from sb3_vlog.common.latent import LOG_SIGMA_MAX, LOG_SIGMA_MIN
    from sb3_vlog.common.policies import INPUT_SCALE_LIMIT

    page = _text("guide/oracle_ready.md")
    assert f"[{LOG_SIGMA_MIN:g}, {LOG_SIGMA_MAX:g}]" in page
    assert f"±{INPUT_SCALE_LIMIT:g}" in page
