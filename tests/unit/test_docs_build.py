"""The documentation site builds with warnings as errors, and its CLI reference is complete.

``mkdocs build --strict`` (mkdocs.yml: broken internal links, missing anchors, pages missing
from the navigation and mkdocstrings problems are all warnings, so all fail the build) runs in
its own process into a temporary folder; the commands of the typer app are listed here
independently of the hook that writes the reference page.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest

pytest.importorskip(
    "mkdocs", reason="mkdocs is not installed: pip install -e '.[docs]' (the test extra has it)"
)

import typer

from cascadesweep.cli import app

ROOT = Path(__file__).resolve().parents[2]
pytestmark = [pytest.mark.timeout(180), pytest.mark.quality]  # a static check of the docs
# HTML and inline-SVG elements; any other tag in a page is prose the browser would swallow
# (`<store>` outside code is an unknown element, `<s>(t)` starts a strikethrough)
HTML_TAGS = set(
    "a abbr article aside audio b blockquote body br button canvas caption cite code col "
    "colgroup data dd del details dfn dialog div dl dt em fieldset figcaption figure footer form "
    "h1 h2 h3 h4 h5 h6 head header hgroup hr html i iframe img input ins kbd label legend li "
    "link main mark menu meta meter nav noscript object ol optgroup option output p picture pre "
    "progress q samp script search section select slot small source span strong style sub "
    "summary sup table tbody td template textarea tfoot th thead time title tr track u ul var "
    "video wbr svg path g circle rect line polyline polygon ellipse defs use symbol".split()
)


class _Tags(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.tags: set[str] = set()

    def handle_starttag(self, tag: str, attrs: object) -> None:
        self.tags.add(tag)


def _commands(command, path: tuple[str, ...]) -> list[tuple[tuple[str, ...], bool]]:
    found = [(path, bool(getattr(command, "hidden", False)))]
    for name, sub in (getattr(command, "commands", None) or {}).items():
        found += _commands(sub, (*path, name))
    return found


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=170,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    assert "WARNING" not in result.stderr, result.stderr
    return out


def test_the_site_builds_strictly_with_every_page(site):
    for page in ("index.html", "getting-started/index.html", "how-to/slurm/index.html",
                 "reference/cli/index.html", "reference/api/model/index.html",
                 "results/index.html", "benchmarks/index.html"):  # fmt: skip
        assert (site / page).is_file(), page
    # the results' figures are copied beside the page that links them
    figures = sorted(p.name for p in (ROOT / "docs" / "figures").glob("*.png"))
    assert figures and all((site / "figures" / name).is_file() for name in figures)
    for page in site.rglob("*.html"):
        parser = _Tags()
        parser.feed(page.read_text())
        assert parser.tags <= HTML_TAGS, (page, parser.tags - HTML_TAGS)


def test_the_cli_reference_lists_every_command_of_the_app(site):
    html = (site / "reference" / "cli" / "index.html").read_text()
    commands = _commands(typer.main.get_command(app), ("cascadesweep",))
    visible = [path for path, hidden in commands if not hidden]
    assert len(visible) > 10  # the groups' commands are walked, not only the top level
    for path in visible:
        assert f'id="{"-".join(path)}"' in html, path
        assert f"Usage: {' '.join(path)} " in html, path  # its --help, as the terminal shows it
    for path, hidden in commands:
        if hidden:  # old names: listed as such, not as commands
            assert f"<code>{' '.join(path)}</code>" in html and f'id="{"-".join(path)}"' not in html


def test_the_api_reference_renders_the_docstrings(site):
    model = (site / "reference" / "api" / "model" / "index.html").read_text()
    assert 'id="cascadesweep.model.simulate"' in model
    assert 'id="cascadesweep.model.make_params"' in model
    store = (site / "reference" / "api" / "store" / "index.html").read_text()
    assert 'id="cascadesweep.storage.store.RunStore.load_catalogue"' in store
    # the docstrings' reST became Markdown: roles links or code, simple tables tables
    for page in (site / "reference" / "api").rglob("*.html"):
        html = page.read_text()
        assert not re.search(r":(func|class|mod|meth|attr|data):`", html), page
        assert "=====" not in html, page
    io = (site / "reference" / "api" / "io" / "index.html").read_text()
    assert "<td><code>idtrackerai</code></td>" in io  # the formats table of cascadesweep.io


def test_the_readme_links_only_to_files_that_exist():
    text = (ROOT / "README.md").read_text()
    links = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    local = [link for link in links if "://" not in link]
    assert local, "the README links to the documentation pages"
    missing = [link for link in local if not (ROOT / link).exists()]
    assert not missing, missing


def test_getting_started_gives_the_readme_s_two_commands():
    def commands(path: Path) -> list[str]:
        return re.findall(r"```bash\n(python3 -m venv .venv .*?)\n```", path.read_text())

    readme = commands(ROOT / "README.md")
    assert len(readme) == 2, readme  # the main job and the test command
    assert commands(ROOT / "docs" / "getting-started.md") == readme
