"""The site's MkDocs hook (``hooks:`` in ``mkdocs.yml``): what the site shows from outside
``docs/``, and the one page it generates.

MkDocs serves only what lies under ``docs_dir``. Rather than copy files there (two copies that
drift) or symlink them (lost on some checkouts and platforms), the hook adds the repository's
own files to the build as virtual files at their repository paths (``studies/laws/README.md``
is the page ``studies/laws/``, beside its figures), read where they are:

- ``README.md`` as the home page, ``CHANGELOG.md``;
- every study's ``README.md``, records (``*.md``) and figures under ``studies/``;
- ``benchmarks/*.md``; the notebooks (``notebooks/*.ipynb``, rendered by mkdocs-jupyter);
- ``reference/configuration.md``, generated from the Scenario dataclasses at each build
  (``docs/config_reference.py``), so it cannot go stale.

Every page writes its links as on GitHub, relative to its own place in the repository
(``docs/guide/campaigns.md`` links ``../../studies/laws/README.md``); the hook maps them to the
site's paths (``docs/X`` is the site's ``X``, ``README.md`` its home page).
"""

from __future__ import annotations

import posixpath
import re
import sys
from pathlib import Path

from mkdocs.plugins import event_priority
from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parent.parent
#: Repository files the site shows, as glob patterns from the repository's top.
EXTERNAL = (
    "README.md",
    "CHANGELOG.md",
    "studies/**/*.md",
    "studies/**/*.png",
    "benchmarks/*.md",
    "notebooks/*.ipynb",
)
REFERENCE = "reference/configuration.md"
_EXTERNAL: dict[str, str] = {}  # this build's external files: site path -> repository path
_LINK = re.compile(r"(!?\[[^\]]*\]\()([^()\s]+)(\))")


def site_path(repo_path: str) -> str:
    """The site's source path (``src_uri``) of a repository file."""
    if repo_path == "README.md":
        return "index.md"
    return repo_path.removeprefix("docs/")


def repo_path(src_uri: str, external: dict[str, str]) -> str:
    """The repository path of a page of the site."""
    return external.get(src_uri, "docs/" + src_uri)


@event_priority(100)  # before mkdocs-jupyter's on_files, which must see the notebooks
def on_files(files: Files, config) -> Files:
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        from config_reference import reference_markdown
    finally:
        sys.path.pop(0)
    _EXTERNAL.clear()
    external = _EXTERNAL
    for pattern in EXTERNAL:
        for path in sorted(ROOT.glob(pattern)):
            rel = path.relative_to(ROOT).as_posix()
            src = site_path(rel)
            external[src] = rel
            if src == rel:  # a real file whose source folder is the repository's top
                files.append(File(rel, str(ROOT), config["site_dir"], config["use_directory_urls"]))
            else:
                files.append(File.generated(config, src, abs_src_path=str(path)))
    files.append(File.generated(config, REFERENCE, content=reference_markdown()))
    return files


def on_page_markdown(markdown: str, page, config, files: Files) -> str:
    """Maps the page's repository-relative links to the site's paths."""
    external = _EXTERNAL
    here = repo_path(page.file.src_uri, external)
    known = {f.src_uri for f in files}

    def mapped(match: re.Match) -> str:
        target = match[2]
        if re.match(r"^[a-z]+:|^#|^/", target):
            return match[0]
        path, _, anchor = target.partition("#")
        resolved = posixpath.normpath(posixpath.join(posixpath.dirname(here), path))
        src = site_path(resolved)
        if src not in known:
            return match[0]  # left as written: a strict build reports it
        link = posixpath.relpath(src, posixpath.dirname(page.file.src_uri) or ".")
        return match[1] + link + (f"#{anchor}" if anchor else "") + match[3]

    return _LINK.sub(mapped, markdown)
