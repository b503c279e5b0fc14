"""The README's examples run as written: its files are written out, its Python blocks run."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCK = re.compile(r"```(python|toml)\n(.*?)```", flags=re.DOTALL)
FILE = re.compile(r"^# file: (\S+)\n")


def blocks() -> list[tuple[str, str]]:
    return BLOCK.findall(README.read_text())


def test_readme_has_examples():
    kinds = [kind for kind, _ in blocks()]
    assert kinds.count("python") >= 3 and kinds.count("toml") >= 1


@pytest.mark.filterwarnings("error")
def test_readme_examples_run(tmp_path, monkeypatch, capsys):
    """Blocks headed ``# file: NAME`` are saved as files first; the other Python blocks
    then run, in order, in one namespace, from the folder holding those files."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    for _, text in blocks():
        named = FILE.match(text)
        if named:
            (tmp_path / named.group(1)).write_text(text)
    namespace: dict = {}
    for kind, text in blocks():
        if kind == "python" and not FILE.match(text):
            exec(compile(text, str(README), "exec"), namespace)  # the blocks build on each other
    out = capsys.readouterr().out
    assert "elevation" in out
    for module in ("my_stages",):
        sys.modules.pop(module, None)
