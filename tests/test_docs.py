"""The repository stands alone: no reference to files outside it, links that resolve,
and a README tour that runs as written."""

import os
import re
import subprocess

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _tracked() -> list[str]:
    try:
        out = subprocess.run(
            ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [p for p in out.splitlines() if os.path.isfile(os.path.join(ROOT, p))]


def test_nothing_refers_to_files_outside_the_repository():
    # Built from pieces, so that this file does not name them itself.
    outside = ("shared" + "/", "REFERENCES" + ".md")
    for path in _tracked():
        try:
            with open(os.path.join(ROOT, path), encoding="utf-8") as f:
                text = f.read()
        except UnicodeDecodeError:
            continue  # binary
        for needle in outside:
            assert needle not in text, f"{path} names {needle}"


def test_relative_links_of_the_documents_resolve():
    pages = ["README.md", "DEVELOPERS.md", "benchmarks/README.md"]
    pages += [f"docs/{p}" for p in os.listdir(os.path.join(ROOT, "docs"))]
    for page in pages:
        with open(os.path.join(ROOT, page), encoding="utf-8") as f:
            text = f.read()
        for target in re.findall(r"\]\(([^)#]+)\)", text):
            if "://" in target:
                continue
            where = os.path.join(ROOT, os.path.dirname(page), target)
            assert os.path.exists(where), f"{page} links to missing {target}"


def test_the_license_citation_and_changelog_are_there():
    for name in ("LICENSE", "CITATION.cff", "CHANGELOG.md"):
        assert os.path.getsize(os.path.join(ROOT, name)) > 200, name
    with open(os.path.join(ROOT, "LICENSE")) as f:
        assert "Apache License" in f.read(400)


@pytest.mark.slow
def test_the_readme_tour_runs_as_written(capsys):
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as f:
        blocks = re.findall(r"```python\n(.*?)```", f.read(), re.S)
    assert blocks
    for code in blocks:
        exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "simulate == closed form" in out and "RMSE" in out
