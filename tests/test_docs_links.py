"""Every relative link in README.md, CHANGELOG.md, diagrams/README.md and docs/*.md
points to a file that exists and, where it names an anchor (#...), to a heading of that
file (GitHub's anchor rule: lower case, punctuation dropped, spaces to hyphens). Also
every "docs/design.md section N" cited in the package and the tests names a numbered
section that docs/design.md has, and README.md stays a user's page (at most 20 KB)."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", ROOT / "CHANGELOG.md", ROOT / "diagrams" / "README.md",
         *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def _anchors(path: Path) -> set:
    out, in_code = set(), False
    for line in path.read_text().splitlines():
        if line.startswith("```"):
            in_code = not in_code
        if in_code or not line.startswith("#"):
            continue
        title = line.lstrip("#").strip().lower()
        title = re.sub(r"[^\w\- ]", "", title)
        out.add(title.replace(" ", "-"))
    return out


def _links(path: Path):
    text = re.sub(r"```.*?```", "", path.read_text(), flags=re.S)
    text = re.sub(r"`[^`\n]*`", "", text)
    for target in LINK.findall(text):
        if re.match(r"[a-z]+:", target):  # http:, https:, mailto:
            continue
        yield target


def test_relative_links_resolve():
    bad = []
    for page in PAGES:
        if not page.exists():
            continue
        for target in _links(page):
            file_part, _, anchor = target.partition("#")
            dest = (page.parent / file_part).resolve() if file_part else page
            if not dest.exists():
                bad.append(f"{page.relative_to(ROOT)}: {target} (no such file)")
            elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
                bad.append(f"{page.relative_to(ROOT)}: {target} (no such heading)")
    assert not bad, "\n".join(bad)


def test_design_section_citations_exist():
    sections = {int(m) for m in re.findall(r"^## (\d+)\. ",
                                           (ROOT / "docs" / "design.md").read_text(), re.M)}
    cited = []
    for path in [*(ROOT / "dreamer_drake").rglob("*.py"), *(ROOT / "tests").glob("*.py")]:
        for n in re.findall(r"design\.md section (\d+)", path.read_text()):
            cited.append((path.relative_to(ROOT), int(n)))
    missing = [f"{p}: section {n}" for p, n in cited if n not in sections]
    assert not missing, "\n".join(missing)


def test_readme_is_a_users_page():
    text = (ROOT / "README.md").read_text()
    assert len(text.encode()) <= 20_000, len(text.encode())
    # The set-up commands .ci/run and the users rely on.
    assert "pip install -e '.[test]' && python -m pytest -q tests" in text


# History lives in git and CHANGELOG.md: no file of the repository refers to the work's
# sessions or issue numbers. The files below are being rewritten by their owners, who
# remove them from this set as they drop their last such reference (FIELDS.md is
# generated from the estimator's and the controller's config comments). A file here
# that no longer has one is not an error, so their work does not wait on this test.
PENDING = set()
HISTORY = re.compile(r"\b(sess" r"ions?|iss" r"ues?)[\s#-]+\d+", re.I)


def test_no_session_or_issue_numbers():
    import subprocess
    import pytest
    try:
        files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True,
                               text=True, check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    found = []
    for name in files:
        if name.startswith("results/") or name == "CHANGELOG.md":
            continue  # measured data as recorded; the changelog is the history
        path = ROOT / name
        if path.suffix not in {".py", ".md", ".yaml", ".yml", ".ipynb", ".toml", ".txt",
                               ".lcm", ".urdf", ".dot", ""} or not path.is_file():
            continue
        hit = HISTORY.search(path.read_text(errors="replace"))
        if hit and name not in PENDING:
            found.append(f"{name}: {hit.group(0)!r}")
    assert not found, "\n".join(found)
