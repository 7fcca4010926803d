"""MkDocs hook: the README is the site's home page, and a page's link to a repository file outside
``docs/`` (the README, a results figure or summary) is served from a copy in the site under ``repo/``.

The pages are written to read on GitHub as well, so they link repository files by relative paths
(``../README.md``, ``../results/envelope/envelope-v0/az_cdf.png``). MkDocs only knows the files under
``docs/`` and, under ``--strict``, fails on such a link. This hook adds each linked file to the build
(a linked Markdown file becomes a page, whose own links are followed the same way) and rewrites the
link to it; a link to a file that does not exist is left alone, so strict mode still fails on it.
"""

from __future__ import annotations

import posixpath
import re
from pathlib import Path

from mkdocs.config.defaults import MkDocsConfig
from mkdocs.structure.files import File, Files, InclusionLevel
from mkdocs.structure.pages import Page

# [text](target) and ![alt](target); the target has no spaces and no scheme
LINK = re.compile(r"(\]\()([^)\s#]+)(#[^)\s]*)?(\))")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.MULTILINE | re.DOTALL)
HOME = "index.md"
COPIES = "repo"


def _roots(config: MkDocsConfig) -> tuple[Path, Path]:
    docs = Path(config.docs_dir).resolve()
    return docs, docs.parent


def _source(file: File) -> Path:
    return Path(file.abs_src_path).resolve()


def _targets(md: Path) -> list[Path]:
    """The local files a Markdown file links to (code blocks left out)."""
    text = FENCE.sub("", md.read_text(encoding="utf-8"))
    return [(md.parent / m.group(2)).resolve() for m in LINK.finditer(text) if "://" not in m.group(2)
            and not m.group(2).startswith("mailto:")]


def _uri(target: Path, docs: Path, repo: Path) -> str | None:
    """Where the site serves a repository file: None for one it does not (outside the repo, absent)."""
    if target == repo / "README.md":
        return HOME
    if target.is_relative_to(docs):
        return target.relative_to(docs).as_posix()
    if target.is_relative_to(repo) and target.is_file():
        return f"{COPIES}/{target.relative_to(repo).as_posix()}"
    return None


def on_files(files: Files, config: MkDocsConfig) -> Files:
    docs, repo = _roots(config)
    if files.get_file_from_path(HOME) is None:
        files.append(File.generated(config, HOME, abs_src_path=str(repo / "README.md")))
    # every repository file reachable by links from the pages, Markdown files followed transitively
    todo = [_source(f) for f in files.documentation_pages()]
    seen = set(todo)
    while todo:
        for target in _targets(todo.pop()):
            uri = _uri(target, docs, repo)
            if uri is None or not uri.startswith(COPIES + "/") or files.get_file_from_path(uri):
                continue
            # a copied page is reachable by its link but stays out of the nav and the search index
            files.append(File.generated(config, uri, abs_src_path=str(target),
                                        inclusion=InclusionLevel.NOT_IN_NAV))
            if target.suffix == ".md" and target not in seen:
                seen.add(target)
                todo.append(target)
    return files


def on_page_markdown(markdown: str, page: Page, config: MkDocsConfig, files: Files) -> str:
    docs, repo = _roots(config)
    here = _source(page.file).parent
    base = posixpath.dirname(page.file.src_uri)
    fences = [m.span() for m in FENCE.finditer(markdown)]

    def rewrite(m: re.Match[str]) -> str:
        target = m.group(2)
        if "://" in target or target.startswith("mailto:") or any(a <= m.start() < b for a, b in fences):
            return m.group(0)
        uri = _uri((here / target).resolve(), docs, repo)
        if uri is None:
            return m.group(0)
        return f"{m.group(1)}{posixpath.relpath(uri, base or '.')}{m.group(3) or ''}{m.group(4)}"

    return LINK.sub(rewrite, markdown)
