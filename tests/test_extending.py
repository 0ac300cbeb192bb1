"""docs/extending.md stays true: every path it names exists, every `tiltsitl` command of its
worked example parses (with the template written where the example writes it), and its table's
homes are where the code keeps them."""

import re
import shlex
from pathlib import Path

import pytest

from sim.cli.main import build_parser, main as tiltsitl

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "extending.md"


def test_every_path_the_page_names_exists():
    text = DOC.read_text()
    paths = set(re.findall(r"`((?:autopilot|sim|gcs|params|tests|docs)/[\w/.-]+)`", text))
    paths |= set(re.findall(r"\(`((?:autopilot|sim|gcs|params|tests)/[\w/.-]+\.py)`", text))
    assert len(paths) >= 10
    missing = sorted(p for p in paths if "NAME" not in p and not (ROOT / p.rstrip("/")).exists())
    assert not missing, missing


def test_the_worked_example_parses(tmp_path, monkeypatch):
    text = DOC.read_text()
    block = text[text.index("```sh"):]
    block = block[:block.index("```", 5)]
    lines = [ln.split("  #")[0].strip() for ln in block.splitlines()[1:]]
    commands = [shlex.split(ln) for ln in lines if ln.startswith("tiltsitl ")]
    assert len(commands) >= 10
    monkeypatch.chdir(tmp_path)
    (tmp_path / "laws").mkdir()
    assert commands[0][:3] == ["tiltsitl", "controller", "new"]
    assert tiltsitl(commands[0][1:]) == 0                  # writes laws/mylaw.py, as the page says
    assert (tmp_path / "laws" / "mylaw.py").exists()
    parser = build_parser()
    for words in commands[1:]:
        args = parser.parse_args(words[1:])              # the law file must load: its type checks it
        assert callable(args.func), words


def test_the_homes_in_the_table_are_the_code_s():
    from autopilot.control.registry import BUILTIN_LAWS, ENTRY_POINT_GROUP
    from autopilot.modes.base import TRAITS
    from sim.world import WORLD_OPTIONS

    text = DOC.read_text()
    assert ENTRY_POINT_GROUP in text and "BUILTIN_LAWS" in text and len(BUILTIN_LAWS) == 8
    assert "TRAITS" in text and len(TRAITS) == 12 and "--world KEY=VALUE" in text and "gusts" in WORLD_OPTIONS
    with pytest.raises(SystemExit):
        build_parser().parse_args(["run", "--world", "no_such_option=1"])
