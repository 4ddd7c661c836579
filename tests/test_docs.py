"""The documentation site: it builds with warnings as errors (which runs every tutorial to its
end), every public module is on an API page, and no internal link, anchor or image is broken."""

from __future__ import annotations

import importlib.util
import os
import pkgutil
import re
import subprocess
import sys
import textwrap
import unicodedata
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
HAVE_MKDOCS = all(importlib.util.find_spec(name) for name in ("mkdocs", "material", "mkdocstrings", "mkdocs_gallery"))
needs_mkdocs = pytest.mark.skipif(not HAVE_MKDOCS, reason='the docs tools are not installed: pip install -e ".[docs]"')

MARKDOWN = (
    sorted(DOCS.glob("*.md"))
    + sorted(DOCS.glob("api/*.md"))
    + [
        ROOT / "README.md",
        ROOT / "recipes" / "README.md",
        ROOT / "benchmarks" / "README.md",
        ROOT / "reskill_rl" / "assets" / "skills" / "README.md",
    ]
)
"""Every hand-written Markdown file whose links the link check reads (the tutorials' pages are
generated; the strict build checks theirs)."""

LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
FENCE = re.compile(r"^\s*(```|~~~)")


def _mkdocs(config: Path, site: Path) -> subprocess.CompletedProcess:
    env = {
        **os.environ,
        "OMP_NUM_THREADS": "1",
        "MUJOCO_GL": "egl",
        "NO_MKDOCS_2_WARNING": "1",
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    return subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(config), "-d", str(site)],
        cwd=config.parent,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )


# -- the site -------------------------------------------------------------------------------------
@needs_mkdocs
@pytest.mark.timeout(900)
def test_the_site_builds_strictly_and_runs_every_tutorial(tmp_path):
    """``mkdocs build --strict``: no warning anywhere (links, docstrings, cross-references), and
    mkdocs-gallery runs each tutorial to its end (``abort_on_example_error``): their pages hold
    the output of their last cell."""
    result = _mkdocs(ROOT / "mkdocs.yml", tmp_path / "site")
    assert result.returncode == 0, result.stderr[-6000:]
    tutorials = sorted(p.stem for p in (DOCS / "tutorials").glob("tutorial_*.py"))
    assert len(tutorials) >= 5
    for name in tutorials:
        page = tmp_path / "site" / "generated" / "tutorials" / name / "index.html"
        assert "Total running time of the script" in page.read_text(), f"{name} was not executed"
    assert (tmp_path / "site" / "api" / "agent" / "index.html").read_text().count("SkillEnv") > 3


@needs_mkdocs
def test_the_strict_build_fails_on_a_broken_link_anchor_or_image(tmp_path):
    """The site's own validation settings turn each kind of broken internal reference into a
    failed build (checked on a throwaway site, without the plugins)."""
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text().split("\nplugins:")[0])
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "index.md").write_text("# Home\n\n## A section\n\n[ok](other.md#b-section)\n")
    (tmp_path / "docs" / "other.md").write_text("# Other\n\n## B section\n\n[ok](index.md#a-section)\n")
    site = {"site_name": "t", "docs_dir": "docs", "validation": config["validation"], "nav": ["index.md", "other.md"]}
    (tmp_path / "mkdocs.yml").write_text(yaml.safe_dump(site))
    assert _mkdocs(tmp_path / "mkdocs.yml", tmp_path / "site").returncode == 0
    for broken in ("[x](missing.md)", "[x](other.md#no-such-section)", "![x](images/missing.png)"):
        (tmp_path / "docs" / "other.md").write_text(f"# Other\n\n{broken}\n")
        result = _mkdocs(tmp_path / "mkdocs.yml", tmp_path / "site")
        assert result.returncode != 0, f"{broken} passed the strict build"


# -- the API reference ----------------------------------------------------------------------------
def test_every_public_module_is_on_an_api_page():
    """Each module of the package (not ``_private`` ones) has a ``::: module`` directive on a page
    of ``docs/api/``: a new module without one fails here. The recipes are documented from their
    files (``::: recipes.ppo``, the top-level ``recipes/``), which is the package ``reskill_rl.recipes``."""
    import reskill_rl.recipes

    modules = {"reskill_rl", "reskill_rl.recipes"} | {
        m.name
        for path, prefix in ((reskill_rl.__path__, "reskill_rl."), (reskill_rl.recipes.__path__, "reskill_rl.recipes."))
        for m in pkgutil.walk_packages(path, prefix)
        if not any(part.startswith("_") for part in m.name.split("."))
    }
    documented = {
        re.sub(r"^recipes\b", "reskill_rl.recipes", m)
        for page in (DOCS / "api").glob("*.md")
        for m in re.findall(r"^::: ([\w.]+)", page.read_text(), re.M)
    }
    assert modules - documented == set(), "modules on no page of docs/api/"
    assert documented - modules == set(), "docs/api/ names modules that do not exist"


# -- the link check -------------------------------------------------------------------------------
def slug(heading: str) -> str:
    """The anchor MkDocs (Python-Markdown's ``toc``) gives a heading: markup dropped, lower case,
    punctuation removed, spaces and dashes joined to one dash."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading).replace("`", "")
    text = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode()
    text = re.sub(r"[^\w\s-]", "", text).strip().lower()
    return re.sub(r"[-\s]+", "-", text)


def anchors(path: Path) -> set[str]:
    """The anchors of a Markdown file's headings, outside code fences."""
    found, fenced = set(), False
    for line in path.read_text().splitlines():
        if FENCE.match(line):
            fenced = not fenced
        elif not fenced and (match := HEADING.match(line)):
            found.add(slug(match.group(2)))
    return found


GENERATED = "generated/"
"""Links into the pages mkdocs-gallery writes at build time (``docs/generated/``) are left to the
strict build, which checks them once they exist: on a clean checkout they do not yet."""


def broken_links(path: Path) -> list[str]:
    """Relative links and images of a Markdown file that point at nothing: a missing file, or a
    heading anchor missing from the target (``page.md#section``, ``#section``). Links with a
    scheme (``https:``, ``mailto:``), links into :data:`GENERATED` and links inside code are not
    checked."""
    problems, fenced = [], False
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
        if fenced:
            continue
        for target in LINK.findall(re.sub(r"`[^`]*`", "", line)):
            if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("/") or target.startswith(GENERATED):
                continue
            file_part, _, anchor = target.partition("#")
            destination = (path.parent / file_part).resolve() if file_part else path
            if not destination.exists():
                problems.append(f"{path.name}:{number}: {target} (no such file)")
            elif anchor and destination.suffix == ".md" and anchor not in anchors(destination):
                problems.append(f"{path.name}:{number}: {target} (no heading #{anchor})")
    return problems


def test_no_internal_link_is_broken():
    problems = [problem for path in MARKDOWN for problem in broken_links(path)]
    assert problems == []


def test_the_link_check_finds_broken_links(tmp_path):
    (tmp_path / "images").mkdir()
    (tmp_path / "images" / "a.png").write_bytes(b"")
    (tmp_path / "other.md").write_text("# Other page\n\n## The `b` section!\n\n```\n# not a heading\n```\n")
    good = tmp_path / "good.md"
    good.write_text(
        textwrap.dedent("""\
        # Good
        [a](other.md) [b](other.md#the-b-section) [c](#good) ![d](images/a.png) [e](https://example.org/x)
        `[not a link](missing.md)`
        """)
    )
    assert broken_links(good) == []
    bad = tmp_path / "bad.md"
    bad.write_text("# Bad\n[a](missing.md) [b](other.md#not-a-heading) ![c](images/b.png) [d](#nowhere)\n")
    assert broken_links(bad) == [
        "bad.md:2: missing.md (no such file)",
        "bad.md:2: other.md#not-a-heading (no heading #not-a-heading)",
        "bad.md:2: images/b.png (no such file)",
        "bad.md:2: #nowhere (no heading #nowhere)",
    ]
