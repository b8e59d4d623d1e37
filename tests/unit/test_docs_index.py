"""The README is an entry point and docs/index.md its index: every page of docs/ linked from
the index, every relative link of both resolving, the README's table of commands the one the
Command records give."""

from __future__ import annotations

import re

from conftest import ROOT

LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def _links(path) -> set[str]:
    return {m for m in LINK.findall(path.read_text()) if not m.startswith(("http:", "https:"))}


def test_the_index_links_every_page_of_docs():
    linked = {(ROOT / "docs" / link).resolve() for link in _links(ROOT / "docs" / "index.md")}
    pages = {p.resolve() for p in (ROOT / "docs").glob("*.md") if p.name != "index.md"}
    assert pages <= linked, sorted(p.name for p in pages - linked)


def test_every_link_of_the_readme_and_the_index_resolves():
    for page in (ROOT / "README.md", ROOT / "docs" / "index.md"):
        missing = [link for link in _links(page) if not (page.parent / link).exists()]
        assert not missing, (page.name, missing)
    assert "docs/index.md" in _links(ROOT / "README.md")


def test_the_readme_is_an_entry_point_with_its_two_commands_first():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 200
    first = "\n".join(lines[:20])
    assert "python build.py && python -m cosim helix" in first and "bash .ci/run" in first


def test_the_readmes_commands_are_the_command_records():
    from cosim.cli.program import command_table

    assert command_table() in (ROOT / "README.md").read_text(), (
        "README.md's table of commands is stale: run python build.py --interface docs/interface.md"
    )
