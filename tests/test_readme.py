"""The README's Python examples run as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # the README's examples train for real

README = Path(__file__).resolve().parent.parent / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


@pytest.mark.parametrize("block", BLOCKS, ids=[f"block{i}" for i in range(len(BLOCKS))])
def test_readme_example_runs(block, tmp_path, monkeypatch, capsys, request):
    monkeypatch.chdir(tmp_path)
    if "from client import" in block:  # a client example talks to the real service
        monkeypatch.setenv("MOFQL_URL", request.getfixturevalue("service").url)
    exec(compile(block, str(README), "exec"), {"__name__": "readme"})
    if "AXES" in block:  # the core quickstart: what its comments say it prints
        out = capsys.readouterr().out
        said = re.findall(r"^# ((?:evade|target|obstacle) only: \w+ after \d+ steps)", block, re.M)
        assert len(said) == 3 and "target only: target" in said[1]
        for line in said:
            assert line in out
