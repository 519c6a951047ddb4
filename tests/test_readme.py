"""The README's Python snippets run as written, and its set-up commands match .ci/run."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README, flags=re.S)


@pytest.mark.parametrize("i", range(len(_blocks("python"))))
def test_python_snippet_runs(i, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a snippet that writes a file (to_csv) writes it here
    code = _blocks("python")[i]
    exec(compile(code, f"README.md python block {i}", "exec"), {"__name__": "__readme__"})
    assert capsys.readouterr().out.strip(), "a README snippet should show its result"


def test_setup_commands_are_the_ones_ci_runs():
    sh = _blocks("sh")
    assert len(sh) == 2, "the README has exactly two set-up commands"
    assert "gimbal-rs run" in sh[0]
    test_cmd = sh[1].strip()
    assert test_cmd in (ROOT / ".ci" / "run").read_text()
