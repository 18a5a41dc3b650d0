"""The documentation in docs/ against the code: the API table against the app's OpenAPI document, the model
sections that docstrings cite, the relative links of the Markdown files, and the rule that code cites papers
and equations rather than issues or sessions."""

import re
from pathlib import Path

import pytest

from server.app import create_app
from server.settings import Settings

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
MARKDOWN = [ROOT / "README.md", ROOT / "CHANGELOG.md", ROOT / "server" / "README.md", ROOT / "validation" / "README.md"]
MARKDOWN += sorted(DOCS.glob("*.md"))
CODE_DIRS = ("ersim", "server", "worker", "tests", "benchmarks", "migrations")


def code_files():
    return [path for folder in CODE_DIRS for path in sorted((ROOT / folder).rglob("*.py"))]


def heading_anchors(path: Path) -> set[str]:
    """GitHub's anchors of the headings of a Markdown file (lower case, punctuation dropped, spaces to '-')."""
    anchors = set()
    for line in path.read_text().splitlines():
        match = re.match(r"#{1,6} (.+)", line)
        if match:
            anchors.add(re.sub(r"[^\w\- ]", "", match[1].strip().lower()).replace(" ", "-"))
    return anchors


def test_api_table_lists_exactly_the_openapi_operations(tmp_path):
    spec = create_app(Settings(data_dir=tmp_path)).openapi()
    served = {
        (method.upper(), re.sub(r"\{[^}]+\}", "{}", path)) for path, ops in spec["paths"].items() for method in ops
    }
    rows = re.findall(r"^\| `(GET|POST|PUT|PATCH|DELETE) (/[^`]*)` \|", (DOCS / "api.md").read_text(), re.M)
    documented = [(method, re.sub(r"\{[^}]+\}", "{}", path)) for method, path in rows]
    assert len(documented) == len(set(documented)), "an operation is listed twice in docs/api.md"
    assert set(documented) == served


def test_model_sections_cited_by_the_code_exist():
    anchors = heading_anchors(DOCS / "model.md")
    cited = {
        (path.relative_to(ROOT).as_posix(), section)
        for path in code_files()
        for section in re.findall(r'docs/model\.md,? \(?"([^"]+)"', path.read_text())
    }
    assert cited, "no docstring cites docs/model.md"
    missing = [(path, section) for path, section in cited if section.lower().replace(" ", "-") not in anchors]
    assert not missing


@pytest.mark.parametrize("doc", MARKDOWN, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_relative_links_resolve(doc):
    if not doc.exists():
        pytest.fail(f"{doc} is missing")
    broken = []
    for target in re.findall(r"\]\(([^)\s]+)\)", doc.read_text()):
        if re.match(r"[a-z]+:", target):
            continue  # http(s), mailto
        file_part, _, anchor = target.partition("#")
        linked = (doc.parent / file_part).resolve() if file_part else doc
        if not linked.exists() or (anchor and linked.suffix == ".md" and anchor not in heading_anchors(linked)):
            broken.append(target)
    assert not broken


def test_code_cites_papers_and_equations_not_issues_or_sessions():
    patterns = re.compile(r"physics\.md|\bissue \d|\b[Ss]ession \d|the issue[ ]asks")
    hits = [
        f"{path.relative_to(ROOT)}:{number}"
        for path in code_files()
        for number, line in enumerate(path.read_text().splitlines(), 1)
        if patterns.search(line)
    ]
    assert not hits
