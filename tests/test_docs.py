"""Every repository path the documentation and the code cite exists (a moved or never-written file
leaves a dangling reference otherwise)."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path
from types import SimpleNamespace

import pytest

from experiments.checks.env_docs import PAGE, render
from hydro_env.env import HydroServoEnv

REPO = Path(__file__).resolve().parent.parent
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
SOURCES = sorted(p for d in ("hydro_env", "agents", "experiments", "tests") for p in (REPO / d).rglob("*.py"))
# a backticked path with a directory part, e.g. `agents/integrators.py` or `results/benchmark/`
CODE_PATH = re.compile(r"`((?:\.?[\w-]+/)+[\w.-]*)`")
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")
CITED_TEST = re.compile(r"\btests/[\w/]+\.py\b")
TOP = ("hydro_env/", "agents/", "experiments/", "tests/", "docs/", "results/", ".ci/")


def _doc_paths(doc: Path) -> list[tuple[str, Path]]:
    text = doc.read_text(encoding="utf-8")
    out = [(m, REPO / m) for m in CODE_PATH.findall(text) if m.startswith(TOP)]
    out += [(m, (doc.parent / m).resolve()) for m in LINK.findall(text) if "://" not in m]
    return out


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(REPO)))
def test_paths_cited_in_docs_exist(doc):
    missing = [cited for cited, path in _doc_paths(doc) if not path.exists()]
    assert not missing, f"{doc.relative_to(REPO)} cites {missing}"


def test_docs_cite_no_file_outside_the_repo():
    outside = [(d.name, m) for d in DOCS for m in re.findall(r"/work/\S+", d.read_text(encoding="utf-8"))]
    outside += [(s.name, m) for s in SOURCES if s.name != "test_docs.py"
                for m in re.findall(r"/work/\S+", s.read_text(encoding="utf-8"))]
    assert not outside


def test_tests_cited_in_code_exist():
    missing = [(str(s.relative_to(REPO)), m) for s in SOURCES
               for m in CITED_TEST.findall(s.read_text(encoding="utf-8")) if not (REPO / m).exists()]
    assert not missing


README_MAX_LINES = 250  # a guide, as the anchors' READMEs are (issue 28); the studies live in docs/
HEADING = re.compile(r"^#{1,6} +(.+?) *$", re.MULTILINE)
FENCED = re.compile(r"^```.*?^```", re.MULTILINE | re.DOTALL)


def _slug(heading: str) -> str:
    """The anchor GitHub and MkDocs both give a heading of words, spaces, hyphens and punctuation."""
    text = re.sub(r"[^\w\- ]", "", heading.replace("`", "").strip().lower())
    return re.sub(r"[\s-]+", "-", text).strip("-")


def test_readme_is_a_guide_of_at_most_250_lines():
    n = len((REPO / "README.md").read_text(encoding="utf-8").splitlines())
    assert n <= README_MAX_LINES, f"README.md has {n} lines (at most {README_MAX_LINES})"


def test_readme_links_resolve_with_their_anchors():
    text = FENCED.sub("", (REPO / "README.md").read_text(encoding="utf-8"))
    bad = []
    for target, anchor in re.findall(r"\]\(([^)#\s]*)(?:#([^)\s]*))?\)", text):
        if "://" in target:
            continue
        path = (REPO / target) if target else REPO / "README.md"
        if not path.exists():
            bad.append(f"{target} (no such file)")
        elif anchor and path.suffix == ".md":
            slugs = {_slug(h) for h in HEADING.findall(FENCED.sub("", path.read_text(encoding="utf-8")))}
            if anchor not in slugs:
                bad.append(f"{target}#{anchor} (no such heading)")
    assert not bad, f"README.md links to {bad}"


def test_readme_holds_the_leaderboard_markers_once_in_order():
    text = (REPO / "README.md").read_text(encoding="utf-8")
    start, end = "<!-- leaderboard:start -->", "<!-- leaderboard:end -->"
    assert text.count(start) == 1 and text.count(end) == 1, "one leaderboard block, between its two markers"
    assert text.index(start) < text.index(end)


def test_every_docs_page_is_in_the_site_nav():
    nav = set(re.findall(r":\s*([\w./-]+\.md)\s*$", (REPO / "mkdocs.yml").read_text(encoding="utf-8"),
                         re.MULTILINE))
    pages = {p.name for p in (REPO / "docs").glob("*.md")}
    assert not pages - nav, f"docs pages missing from mkdocs.yml's nav: {sorted(pages - nav)}"
    assert "index.md" in nav  # the README, served as the home page by docs/hooks/repo_links.py


def test_environment_page_is_the_env_docstring():
    assert PAGE.read_text(encoding="utf-8") == render(), \
        ("docs/environment.md differs from HydroServoEnv's docstring: "
         "run python -m experiments.checks.env_docs")


def test_environment_page_refuses_a_docstring_without_gymnasium_sections(monkeypatch):
    doc = HydroServoEnv.__doc__
    monkeypatch.setattr(HydroServoEnv, "__doc__", doc.replace("## Rewards", "## Reward"))
    with pytest.raises(ValueError, match=r"lacks the section\(s\) \['Rewards'\]"):
        render()


def _hook():
    spec = importlib.util.spec_from_file_location("repo_links", REPO / "docs" / "hooks" / "repo_links.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_site_hook_serves_repository_files_and_leaves_broken_links_broken():
    hook = _hook()
    docs = REPO / "docs"
    page = SimpleNamespace(file=SimpleNamespace(abs_src_path=str(docs / "envelope.md"),
                                                src_uri="envelope.md"))
    config = SimpleNamespace(docs_dir=str(docs))
    md = ("[home](../README.md#install-and-quick-start) ![map](../results/envelope/envelope-v0/az_cdf.png) "
          "[page](design.md) [gone](../results/no-such-file.png) [web](https://example.org/x.md)\n"
          "```\n[in code](../README.md)\n```\n")
    out = hook.on_page_markdown(md, page=page, config=config, files=None)
    assert "[home](index.md#install-and-quick-start)" in out
    assert "![map](repo/results/envelope/envelope-v0/az_cdf.png)" in out
    assert "[page](design.md)" in out and "[web](https://example.org/x.md)" in out
    assert "[gone](../results/no-such-file.png)" in out   # left for mkdocs --strict to refuse
    assert "[in code](../README.md)" in out               # code blocks are not rewritten
    # from the home page (the README at the repository's top), links into docs/ lose their prefix
    home = SimpleNamespace(file=SimpleNamespace(abs_src_path=str(REPO / "README.md"), src_uri="index.md"))
    out = hook.on_page_markdown("[env](docs/environment.md) [fig](results/bench.json)", page=home,
                                config=config, files=None)
    assert out == "[env](environment.md) [fig](repo/results/bench.json)"


# modules the docs already document while their issue builds them (issue 30); remove a name once it lands
PENDING_MODULES: set[str] = set()  # modules a page may cite before they land (none now)
RUN_MODULE = re.compile(r"python\s+-m\s+((?:hydro_env|agents|experiments)[\w.]*)")


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(REPO)))
def test_modules_the_docs_run_exist(doc):
    """A `python -m MODULE` of the project's packages in a page names a module that is there (a moved
    or renamed job leaves a command that fails otherwise)."""
    text = doc.read_text(encoding="utf-8")
    cited = {m.rstrip(".") for m in RUN_MODULE.findall(text)}
    missing = sorted(m for m in cited - PENDING_MODULES if importlib.util.find_spec(m) is None)
    assert not missing, f"{doc.relative_to(REPO)} runs {missing}, which do not exist"
