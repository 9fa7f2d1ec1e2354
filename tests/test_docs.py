"""Every ```python block of the docs and the README runs, so the docs cannot drift from the code.

Blocks of one page run in order in one namespace (a page may build on its earlier blocks), in a
temporary working directory.
"""

import contextlib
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


NO_NETWORK = """
import socket, sys

def refuse(*args, **kwargs):
    raise OSError("the docs build tried to use the network")

socket.socket.connect = socket.socket.connect_ex = refuse
socket.create_connection = socket.getaddrinfo = refuse

from sphinx.cmd.build import main

sys.exit(main(sys.argv[1:]))
"""


def test_the_build_works_offline_with_local_mathjax_and_inventories(tmp_path: Path) -> None:
    """A build with every socket refused: math from the packaged MathJax, links from the local inventories."""
    import subprocess
    import sys

    docs = ROOT / "docs"
    pages = [docs / "guide" / "vlog_method.md", docs / "modules" / "vlog.md"]
    result = subprocess.run(
        [sys.executable, "-c", NO_NETWORK, "-q", "-b", "html", str(docs), str(tmp_path), *map(str, pages)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    assert "intersphinx" not in result.stderr and "network" not in result.stderr, result.stderr
    html = (tmp_path / "guide" / "vlog_method.html").read_text()
    assert 'src="../_static/mathjax/tex-chtml.js"' in html  # MathJax shipped with the build
    assert "cdn.jsdelivr.net" not in html and "cdnjs" not in html  # and no CDN
    assert (tmp_path / "_static" / "mathjax" / "tex-chtml.js").stat().st_size > 100_000
    assert r"\(" in html or "math notranslate" in html  # the page has math for it to render
    api = (tmp_path / "modules" / "vlog.html").read_text()
    assert 'href="https://stable-baselines3.readthedocs.io/en/master/modules/dqn.html' in api  # intersphinx


# --- the built site (make docs): skipped when docs/_build/html is absent -----------------------

BUILD = ROOT / "docs" / "_build" / "html"


def built(path: str) -> Path:
    target = BUILD / path
    if not target.exists():
        pytest.skip(f"no docs build ({target.relative_to(ROOT)} is absent; run make docs)")
    return target


def resolve(dotted: str) -> object:
    """The object a dotted name of the inventory names (the longest importable module, then attributes)."""
    import importlib

    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attr in parts[cut:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(dotted)


def defined_names(module: object) -> set[str]:
    """The names a module's own source binds at the top level (def, class, assignment), not its imports."""
    import ast
    import inspect

    names: set[str] = set()
    for node in ast.parse(inspect.getsource(module)).body:  # type: ignore[arg-type]
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names.update(t.id for t in targets if isinstance(t, ast.Name))
    return names


def public_names() -> list[tuple[str, str]]:
    """(module, name) for every public name of sb3_vlog.

    A package's public names are its ``__all__`` (without one: the classes and functions its
    ``__init__`` defines); a module's are the names of its explicit ``__all__`` that it defines
    itself (a module that only re-exports, such as a compatibility alias of a moved module, adds
    nothing). Names of another project's objects (sb3-contrib's mask helpers) are left out, and so
    is the command line (``sb3_vlog.commands`` and the ``cli`` modules), whose reference is the
    ``sb3-vlog`` help and the pages that describe each command.
    """
    import importlib
    import inspect
    import pkgutil

    import sb3_vlog

    found = [("sb3_vlog", name) for name in sb3_vlog.__all__]
    for info in pkgutil.walk_packages(sb3_vlog.__path__, "sb3_vlog."):
        parts = info.name.split(".")
        if "commands" in parts or parts[-1] in {"cli", "cli_errors", "__main__"}:
            continue
        module = importlib.import_module(info.name)
        names = getattr(module, "__all__", None)
        if names is None:
            if not info.ispkg:
                continue
            names = [
                n
                for n, o in vars(module).items()
                if not n.startswith("_") and (inspect.isclass(o) or inspect.isfunction(o)) and o.__module__ == info.name
            ]
        elif not info.ispkg:
            names = sorted(set(names) & defined_names(module))
        for name in names:
            obj = getattr(module, name)
            home = getattr(obj, "__module__", None) if (inspect.isclass(obj) or inspect.isfunction(obj)) else None
            if home is not None and not home.startswith("sb3_vlog"):
                continue
            found.append((info.name, name))
    return found


def test_every_public_name_has_an_api_entry() -> None:
    """Every public class, function and constant of sb3_vlog is documented (is in the built objects.inv).

    An object counts as documented under any of its names, as long as the last part is the same:
    ``sb3_vlog.VLOGDQN`` documents ``sb3_vlog.vlog.VLOGDQN`` too.
    """
    from sphinx.util.inventory import InventoryFile

    pytest.importorskip("pymahjong")
    pytest.importorskip("optuna")
    inventory = InventoryFile.loads(built("objects.inv").read_bytes(), uri="")
    documented: set[tuple[str, int]] = set()
    names: set[str] = set()
    for objtype, entries in inventory.data.items():
        if not objtype.startswith("py:"):
            continue
        for dotted in entries:
            names.add(dotted)
            with contextlib.suppress(ImportError, AttributeError):  # e.g. an optional dependency is missing
                documented.add((dotted.rsplit(".", 1)[-1], id(resolve(dotted))))
    public = public_names()
    assert len(public) > 100
    missing = [
        f"{module}.{name}"
        for module, name in public
        if f"{module}.{name}" not in names and (name, id(getattr(resolve(module), name))) not in documented
    ]
    assert not missing, f"public names with no autodoc entry in docs/: {missing}"


CDN = re.compile(r"https?://[^\"' )]*(?:cdn\.jsdelivr|cdnjs|unpkg\.com|googleapis|bootstrapcdn|cdn\.)[^\"' )]*")
HREF = re.compile(r"""(?:href|src)="([^"]*)\"""")
ID = re.compile(r"""\bid="([^"]*)\"""")


def html_pages() -> list[Path]:
    built("index.html")
    return sorted(p for p in BUILD.rglob("*.html") if "_sources" not in p.parts)


def test_the_site_loads_nothing_from_a_cdn() -> None:
    """No page of the built site names a CDN (scripts, styles, fonts: MathJax is shipped with the build)."""
    offenders = {str(p.relative_to(BUILD)): CDN.findall(p.read_text()) for p in html_pages()}
    assert not {page: urls for page, urls in offenders.items() if urls}


def test_every_internal_link_and_anchor_exists() -> None:
    """Every href/src to a local file exists, and every #anchor into an .html page is an id of that page."""
    import html
    from urllib.parse import unquote, urlsplit

    ids: dict[Path, set[str]] = {}

    def ids_of(page: Path) -> set[str]:
        if page not in ids:
            ids[page] = {html.unescape(i) for i in ID.findall(page.read_text())}
        return ids[page]

    broken = []
    pages = html_pages()
    for page in pages:
        for link in HREF.findall(page.read_text()):
            link = html.unescape(link)
            parts = urlsplit(link)
            if parts.scheme or parts.netloc or link.startswith(("mailto:", "javascript:", "data:")):
                continue
            target = (page.parent / unquote(parts.path)).resolve() if parts.path else page
            if not target.exists():
                broken.append(f"{page.relative_to(BUILD)}: {link} (no file)")
            elif parts.fragment and target.suffix == ".html" and unquote(parts.fragment) not in ids_of(target):
                broken.append(f"{page.relative_to(BUILD)}: {link} (no anchor)")
    assert len(pages) > 20
    assert not broken, "\n".join(broken)


def test_wide_tables_scroll_inside_the_page() -> None:
    """Every table of the site sits in furo's table wrapper, which scrolls sideways instead of the page."""
    tables = unwrapped = 0
    for page in html_pages():
        text = page.read_text()
        for match in re.finditer(r'<table class="docutils', text):
            tables += 1
            unwrapped += 'class="table-wrapper' not in text[max(0, match.start() - 300) : match.start()]
    assert tables > 20
    assert unwrapped == 0


def test_intersphinx_links_point_at_the_projects_docs() -> None:
    page = built("modules/vlog.html").read_text()
    assert "https://stable-baselines3.readthedocs.io/en/master/modules/dqn.html#stable_baselines3.dqn.DQN" in page


# --- sources ---------------------------------------------------------------------------------

FENCE = re.compile(r"^(\s*)(`{3,}|~{3,})(.*)$")
MAX_CODE_COLUMNS = 88


def code_block_lines(page: Path) -> list[tuple[int, str]]:
    """(line number, line) of every line inside a fenced code block of a Markdown page.

    MyST directives (```{eval-rst}, ```{toctree}, ...) are not code and are skipped.
    """
    lines, fence, skip = [], None, False
    for number, line in enumerate(page.read_text().splitlines(), start=1):
        match = FENCE.match(line)
        if fence is None:
            if match:
                fence, skip = match.group(2), match.group(3).strip().startswith("{")
            continue
        if match and match.group(2).startswith(fence) and not match.group(3).strip():
            fence = None
            continue
        if not skip:
            lines.append((number, line))
    return lines


def test_code_blocks_fit_the_column() -> None:
    """Every line of a code block in the docs and the README fits in 88 columns, so no block scrolls."""
    too_long = [
        f"{page.relative_to(ROOT)}:{number}: {len(line)} columns"
        for page in pages()
        for number, line in code_block_lines(page)
        if len(line) > MAX_CODE_COLUMNS
    ]
    assert not too_long, "\n".join(too_long)


def test_intersphinx_inventories_are_local_and_current() -> None:
    """The build links to other projects from files in docs/_intersphinx/ (no download), written from the table."""
    import runpy
    import subprocess
    import sys

    docs = ROOT / "docs"
    conf = runpy.run_path(str(docs / "conf.py"))
    assert conf["nitpicky"] is True  # every reference must resolve (make docs also passes -n -W)
    mapping = conf["intersphinx_mapping"]
    assert {"stable_baselines3", "sb3_contrib", "gymnasium", "torch", "numpy", "optuna"} <= set(mapping)
    for key, (url, inventory) in mapping.items():
        assert url.startswith("https://"), key
        assert isinstance(inventory, str) and "://" not in inventory and (docs / inventory).is_file(), key
    script = docs / "scripts" / "intersphinx_inventories.py"
    result = subprocess.run([sys.executable, str(script), "--check"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_every_example_is_on_the_examples_page() -> None:
    """Each example is shown whole, included from its file (so the page cannot drift from it)."""
    page = (ROOT / "docs" / "guide" / "examples.md").read_text()
    for example in sorted((ROOT / "examples").glob("*.py")):
        assert f"```{{literalinclude}} ../../examples/{example.name}\n" in page, example.name
        wide = [n for n, line in enumerate(example.read_text().splitlines(), 1) if len(line) > 88]
        assert not wide, f"{example.name}: lines {wide} are wider than the page's 88 columns"
    assert "guide/examples" in (ROOT / "docs" / "index.md").read_text()


QUICKSTART_START = "<!-- quickstart: start (docs/guide/quickstart.md shows this section too) -->"
QUICKSTART_END = "<!-- quickstart: end -->"


def test_the_readme_and_the_docs_share_one_quickstart() -> None:
    readme = (ROOT / "README.md").read_text()
    assert readme.count(QUICKSTART_START) == 1 and readme.count(QUICKSTART_END) == 1
    page = (ROOT / "docs" / "guide" / "quickstart.md").read_text()
    include = f'```{{include}} ../../README.md\n:start-after: "{QUICKSTART_START}"\n:end-before: "{QUICKSTART_END}"\n```'
    assert include in page
    assert "model.learn(1_200)" not in page  # no second copy to drift


def test_the_quickstart_prints_what_it_says(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    readme = (ROOT / "README.md").read_text()
    section = readme.split(QUICKSTART_START)[1].split(QUICKSTART_END)[0]
    code = BLOCK.findall(section)[0]
    expected = re.findall(r"^```text\n(.*?)^```", section, re.S | re.M)[0].strip()
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md [quickstart]", "exec"), {"__name__": "__docs__"})
    printed = capsys.readouterr().out.strip()
    number = r"[0-9]+(?:\.[0-9]+)?(?:e[-+][0-9]+)?"
    shape = number.join(re.escape(text) for text in re.split(number, expected))  # any numbers, the same words
    assert re.fullmatch(shape, printed), f"the README says it prints {expected!r}, it printed {printed!r}"
    assert int(re.search(r"(\d+)%", printed).group(1)) >= 90  # type: ignore[union-attr]


def test_the_package_metadata_links_to_the_docs_and_the_repository() -> None:
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

    urls = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["urls"]
    assert {"Homepage", "Documentation", "Repository", "Issues", "Changelog"} <= set(urls)
    assert all(url.startswith("https://") for url in urls.values())
