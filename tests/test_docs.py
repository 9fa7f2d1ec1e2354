"""Every ```python block of the docs and the README runs, so the docs cannot drift from the code.

Blocks of one page run in order in one namespace (a page may build on its earlier blocks), in a
temporary working directory.
"""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def pages() -> list[Path]:
    found = [p for p in sorted((ROOT / "docs").rglob("*.md")) if "_build" not in p.parts]
    return [ROOT / "README.md", *found]


def python_blocks(page: Path) -> list[str]:
    return BLOCK.findall(page.read_text())


PAGES_WITH_CODE = [p for p in pages() if python_blocks(p)]


def test_the_docs_have_code_to_check() -> None:
    assert len(PAGES_WITH_CODE) >= 5


@pytest.mark.parametrize("page", PAGES_WITH_CODE, ids=lambda p: str(p.relative_to(ROOT)))
def test_code_blocks_run(page: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__docs__"}
    for i, block in enumerate(python_blocks(page)):
        code = compile(block, f"{page.relative_to(ROOT)} [python block {i + 1}]", "exec")
        exec(code, namespace)


def test_math_renders_offline_with_a_local_mathjax(tmp_path: Path) -> None:
    import subprocess
    import sys

    docs = Path(__file__).resolve().parents[1] / "docs"
    page = docs / "guide" / "vlog_method.md"
    subprocess.run(
        [sys.executable, "-m", "sphinx", "-q", "-b", "html", str(docs), str(tmp_path), str(page)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    html = (tmp_path / "guide" / "vlog_method.html").read_text()
    assert 'src="../_static/mathjax/tex-chtml.js"' in html  # MathJax shipped with the build
    assert "cdn.jsdelivr.net" not in html and "cdnjs" not in html  # and no CDN
    assert (tmp_path / "_static" / "mathjax" / "tex-chtml.js").stat().st_size > 100_000
    assert r"\(" in html or "math notranslate" in html  # the page has math for it to render
