"""The project documents itself: no reference to private working documents or to paths outside
the repository, and every ``docs/<file>.md, "<Heading>"`` reference names a heading that exists.

References look like ``docs/model.md, "Tail drive"`` (optionally in backticks, with escaped quotes
inside Python strings, and with several headings: ``docs/model.md, "A" and "B"``). A heading may
be wrapped across comment lines.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SELF = "tests/test_docs.py"
FORBIDDEN = re.compile(r"\bSPEC\b|\.\./shared|/work/")
QUOTED = r'\\?"((?:[^"\\\n]|\n[ \t]*(?:#[ \t]*)?)+?)\\?"'
REFERENCE = re.compile(
    rf"`?docs/([\w-]+)\.md`?,[ \t]*(?:\n[ \t]*(?:#[ \t]*)?)?(?P<headings>{QUOTED}(?:(?:[ \t]*,[ \t]*|[ \t]+and[ \t]+){QUOTED})*)"
)
DOC_FILE = re.compile(r"\bdocs/([\w-]+)\.md\b")


def _tracked_text_files() -> dict[str, str]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    names = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    out = {}
    for name in names:
        path = ROOT / name
        if name == SELF or not path.is_file():
            continue
        try:
            out[name] = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:  # images and other binaries
            continue
    return out


def _headings(doc: str) -> set[str]:
    return {m.group(1).strip().rstrip("#").strip() for m in re.finditer(r"^#+ (.+)$", doc, re.MULTILINE)}


def _normalise(heading: str) -> str:
    return re.sub(r"\s*\n[ \t]*(?:#[ \t]*)?", " ", heading).strip()


def test_no_private_references_or_outside_paths():
    bad = []
    for name, text in _tracked_text_files().items():
        for i, line in enumerate(text.splitlines(), 1):
            if FORBIDDEN.search(line):
                bad.append(f"{name}:{i}: {line.strip()[:120]}")
    assert not bad, "references to SPEC or to paths outside the repository:\n" + "\n".join(bad)


def test_docs_references_name_existing_files_and_headings():
    files = _tracked_text_files()
    docs = {p.stem: _headings(p.read_text(encoding="utf-8")) for p in (ROOT / "docs").glob("*.md")}
    bad, checked = [], 0
    for name, text in files.items():
        for m in DOC_FILE.finditer(text):
            if m.group(1) not in docs:
                bad.append(f"{name}: docs/{m.group(1)}.md does not exist")
        for m in REFERENCE.finditer(text):
            doc = m.group(1)
            for heading in re.findall(QUOTED, m.group("headings")):
                checked += 1
                heading = _normalise(heading)
                if doc in docs and heading not in docs[doc]:
                    line = text.count("\n", 0, m.start()) + 1
                    bad.append(f'{name}:{line}: docs/{doc}.md has no heading "{heading}"')
    assert checked > 50  # the pattern still finds the references
    assert not bad, "\n".join(bad)


def test_every_heading_is_unique_within_its_file():
    """References name a heading by its text, so two headings of one file must differ."""
    for path in (ROOT / "docs").glob("*.md"):
        found = [m.group(1).strip() for m in re.finditer(r"^#+ (.+)$", path.read_text(encoding="utf-8"), re.MULTILINE)]
        dup = sorted({h for h in found if found.count(h) > 1})
        assert not dup, f"{path.name}: repeated headings {dup}"


def test_readme_python_examples_run(monkeypatch, capsys):
    """README's Python blocks run as written, shortened where they only take time: the 20 s swim to
    1 s, the P2 episode to 50 actions, the random Gymnasium loop to 20 steps; and they print what
    they say (a forward speed, three Euler angles)."""
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 2
    from robofish_mj import tasks

    run = tasks.run
    monkeypatch.setattr(tasks, "run", lambda env, pol, **kw: run(env, pol, max_steps=50))
    for code in blocks:
        code = code.replace("duration=20)", "duration=1.0)").replace("range(1000)", "range(20)")
        exec(compile(code, "README.md", "exec"), {})  # noqa: S102 - the project's own README
    printed = capsys.readouterr().out.split("\n")
    assert 0.0 < float(printed[0]) < 0.3  # the forward speed (m/s) of a 1 s swim from rest
    assert len(printed[1].strip("[]").split()) == 3
