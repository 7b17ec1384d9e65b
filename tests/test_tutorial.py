"""docs/tutorial.md runs as written: its python blocks in order in one namespace, in an
empty folder, after writing its `file=NAME` blocks there."""

from __future__ import annotations

import re
import sys
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "tutorial.md"
BLOCK = re.compile(r"^```(\w+)([^\n]*)\n(.*?)^```$", re.S | re.M)


def blocks() -> list[tuple[str, str | None, str]]:
    """(language, file name or None, code) of every fenced block, in order."""
    out = []
    for lang, info, code in BLOCK.findall(DOC.read_text()):
        name = re.search(r"file=(\S+)", info)
        out.append((lang, name.group(1) if name else None, code))
    return out


def test_tutorial_runs(tmp_path, monkeypatch, capsys):
    found = blocks()
    assert sum(lang == "python" and name is None for lang, name, _ in found) >= 8
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [str(tmp_path), *sys.path])
    namespace: dict = {"__name__": "__tutorial__"}
    for k, (lang, name, code) in enumerate(found):
        if name is not None:
            (tmp_path / name).write_text(code)
        elif lang == "python":
            exec(compile(code, f"{DOC.name} block {k + 1}", "exec"), namespace)
    out = capsys.readouterr().out
    assert "normal_lsq: f_e" in out and "my_plugins.py:normal_lsq: f_e" in out
    assert sorted(p.name for p in (tmp_path / "paraview").iterdir()) == [
        "contacts.dump", "contacts.vtu", "particles.dump", "particles.vtu"]
