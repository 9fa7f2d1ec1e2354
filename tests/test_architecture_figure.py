"""docs/scripts/render_architecture.py draws the architecture figure the method page shows."""

from pathlib import Path

import pytest

pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parents[1]


def test_the_figure_has_both_encoders_the_kl_and_the_decoder(tmp_path: Path, load_script) -> None:
    module = load_script("docs/scripts/render_architecture.py")
    module.main(["--out", str(tmp_path)])
    svg = (tmp_path / "vlog_architecture.svg").read_text()
    for label in ("prior encoder", "posterior encoder", "KL(q", "dueling decoder", "argmax Q", "the oracle is never read"):
        assert label in svg, label


def test_the_method_page_shows_the_checked_in_figure() -> None:
    page = (ROOT / "docs" / "guide" / "vlog_method.md").read_text()
    assert "../_static/vlog_architecture.svg" in page
    assert (ROOT / "docs" / "_static" / "vlog_architecture.svg").is_file()
