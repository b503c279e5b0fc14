"""The README's examples run as written: its files are written out, its Python blocks run."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCK = re.compile(r"```(python|toml)\n(.*?)```", flags=re.DOTALL)
FILE = re.compile(r"^# file: (\S+)\n")
NEEDS_RL = "# needs: rl"
"""The head of a block that needs the ``rl`` extra: :func:`test_readme_rl_example_runs`
runs it, with a short training."""
TRAIN_STEPS = re.compile(r"^TRAIN_STEPS = [\d_]+", flags=re.MULTILINE)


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
        if kind == "python" and not FILE.match(text) and not text.startswith(NEEDS_RL):
            exec(compile(text, str(README), "exec"), namespace)  # the blocks build on each other
    out = capsys.readouterr().out
    assert "elevation" in out
    for module in ("my_stages",):
        sys.modules.pop(module, None)


@pytest.mark.rl
def test_readme_rl_example_runs(tmp_path, monkeypatch):
    """The PPO block as written, but for a few hundred steps (one rollout)."""
    pytest.importorskip(
        "stable_baselines3", reason="Stable-Baselines3 is not installed (pip install -e '.[rl]')"
    )
    monkeypatch.chdir(tmp_path)
    rl = [text for kind, text in blocks() if kind == "python" and text.startswith(NEEDS_RL)]
    assert len(rl) == 1 and TRAIN_STEPS.search(rl[0])
    namespace: dict = {}
    exec(compile(TRAIN_STEPS.sub("TRAIN_STEPS = 512", rl[0]), str(README), "exec"), namespace)
    assert namespace["model"].num_timesteps >= 512
    assert namespace["action"].shape == (32, 2)
    assert (tmp_path / "ppo_gimbal.zip").is_file() and (tmp_path / "vecnormalize.pkl").is_file()
