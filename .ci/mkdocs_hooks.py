"""MkDocs hook: the repository's ``results/`` folder is part of the documentation site.

Docs pages link and embed the reports by their repository paths (``../results/<folder>/table.md``,
``curves.png``), which GitHub's viewer follows as they are. MkDocs only knows the files under
``docs/``; this hook adds every file under ``results/`` to the site (at ``results/...``), so those links
resolve in the built site too, and a link to a results file that does not exist is a broken link like
any other (``mkdocs build --strict`` fails on it).
"""

from __future__ import annotations

from pathlib import Path

from mkdocs.structure.files import File, Files, InclusionLevel


def on_files(files: Files, config) -> Files:
    root = Path(config.docs_dir).parent
    for path in sorted((root / "results").rglob("*")):
        if not path.is_file():
            continue
        rel = path.relative_to(root).as_posix()
        dest = rel
        if path.suffix == ".md":  # rendered as a page beside the others (not in the nav)
            dest = rel[:-3] + ("/index.html" if config.use_directory_urls else ".html")
        files.append(File("../" + rel, config.docs_dir, config.site_dir, config.use_directory_urls,
                          dest_uri=dest, inclusion=InclusionLevel.NOT_IN_NAV))
    return files
