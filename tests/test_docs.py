"""The README and docs/ say nothing stale: every relative link resolves, every command they show parses.

- **Links**: every relative link of README.md and docs/**/*.md (``[text](path)``, ``![alt](path)``,
  ``[ref]: path`` and ``<path>``; not http(s), mailto or a page's own ``#anchor``; an ``#anchor``
  suffix stripped) names a file or folder that exists, relative to the page.
- **Commands**: every command line shown in README.md and docs/*.md (a ```sh / ```console block's
  lines, an inline code span outside the blocks) that runs ``tiltsitl``, ``tiltgcs``, ``python -m
  sim`` or ``python -m autopilot`` (bare or as ``.venv/bin/...``) is read by the real parser of that
  command, ``parse_args`` only: nothing runs. It is split like a shell would (quotes, ``#``
  comments, ``&&`` / ``;`` / ``|`` chains, a trailing ``&``). ``python bench/X.py`` and ``python
  docs/...py`` name scripts that exist; ``pytest -m EXPR`` names registered markers and ``pytest
  tests/x.py`` files that exist. docs/cli.md is the parsers' own output (tests/test_cli_errors.py
  checks it is current), so its commands are not read here; its links are.
- **Synopses and mentions**: a command with a placeholder word (:data:`PLACEHOLDERS`: ``FILE``,
  ``NAME``, ``N``, ``KEY=VALUE``, ``...``; or an ``[optional]`` / ``a|b`` form) cannot be parsed as
  it stands, nor can prose that names a command or an option without its values (``tiltsitl
  campaign run``, ``tiltsitl run --scenario``) when it does not parse; their command words must
  still be commands and every option they name an option of that command.
- The commands are read in a scratch folder that stands for a fresh clone: the repository's top
  level linked into it, plus the files the pages' examples assume (:func:`clone`), so that an
  argument type that opens a file (a law's ``mylaw.py``, a recording) finds what a user would have.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import shlex
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: the pages read: the README and every page of docs/ (their links); the commands of all but the generated reference
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
GENERATED = {ROOT / "docs" / "cli.md"}

#: words that stand for a value the reader chooses: a command holding one is a synopsis (see the module's docstring)
PLACEHOLDERS = {"FILE", "NAME", "VALUE", "KEY", "N", "K", "M", "S", "X", "T", "DIR", "ID", "SPEC", "LAW", "FOLDER",
                "HOST", "PORT", "URL", "LAT", "LON", "ALT", "YAW", "SIGMA", "AH", "HZ", "DEG", "OUT", "LOG", "A", "C",
                "SCENARIO", "COMMAND"}

FENCE = re.compile(r"^```([\w-]*)[^\n]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)
SHELL_FENCES = {"sh", "bash", "shell", "console"}
INLINE_CODE = re.compile(r"(`+)(.+?)\1", re.DOTALL)
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
REF_LINK = re.compile(r"^\s{0,3}\[[^\]]+\]:\s+<?(\S+?)>?(?:\s+\"[^\"]*\")?\s*$", re.MULTILINE)
ANGLE_LINK = re.compile(r"<([^<>\s]+)>")
CHAIN = {"&&", "||", "|", ";", "&"}


# -- reading the pages -------------------------------------------------------------------------

def _prose(text: str) -> str:
    """The page without its fenced blocks and inline code (where a link is not a link)."""
    return INLINE_CODE.sub(" ", FENCE.sub("\n", text))


def relative_links(text: str) -> list[str]:
    """The relative link targets of a page, ``#anchor`` stripped (a page's own anchors left out)."""
    prose = _prose(text)
    found = LINK.findall(prose) + REF_LINK.findall(prose)
    found += [t for t in ANGLE_LINK.findall(prose) if "/" in t or re.search(r"\.\w+$", t)]
    out = []
    for target in found:
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.IGNORECASE) or target.startswith("#"):
            continue                                   # http(s)://, mailto:, ...; an anchor in the page itself
        out.append(target.split("#", 1)[0])
    return out


def command_lines(text: str) -> list[str]:
    """The command lines a page shows: the shell blocks' lines (a console block's ``$`` lines; a
    trailing backslash continues a line) and the inline code spans outside the blocks."""
    lines: list[str] = []
    for lang, body in FENCE.findall(text):
        if lang.lower() not in SHELL_FENCES:
            continue
        joined = re.sub(r"\\\n", " ", body)
        for line in joined.splitlines():
            line = line.strip()
            if lang.lower() == "console":
                if not line.startswith("$ "):
                    continue
                line = line[2:]
            if line and not line.startswith("#"):
                lines.append(line)
    for _, span in INLINE_CODE.findall(FENCE.sub("\n", text)):
        lines.append(" ".join(span.replace("\\|", "|").split()))
    return lines


def segments(line: str) -> list[list[str]]:
    """A shell line's simple commands as argument lists: quotes and ``#`` comments as the shell
    reads them, split at ``&&``, ``||``, ``|``, ``;`` and a trailing ``&``; leading ``VAR=value``
    assignments dropped. A line that is not shell (an unbalanced quote) has none."""
    try:
        words = shlex.split(line, comments=True)
    except ValueError:
        return []
    out, cur = [], []
    for w in words:
        if w in CHAIN:
            out.append(cur)
            cur = []
        else:
            cur.append(w)
    out.append(cur)
    result = []
    for argv in out:
        while argv and re.match(r"^[A-Za-z_][A-Za-z0-9_]*=", argv[0]):
            argv = argv[1:]
        if argv:
            result.append(argv)
    return result


# -- the commands ------------------------------------------------------------------------------

def _sitl_parser():
    from sim.cli.main import build_parser
    return build_parser()


def _gcs_parser():
    from gcs.cli import build_parser
    return build_parser()


def _physics_parser():
    from sim.process import build_parser
    return build_parser()


def _flight_stack_parser():
    from autopilot.app import build_parser
    return build_parser()


#: a program (as a README shows it) -> the function that builds its real parser
PROGRAMS: dict[str, Callable[[], argparse.ArgumentParser]] = {
    "tiltsitl": _sitl_parser, "tiltgcs": _gcs_parser,
    "python -m sim": _physics_parser, "python -m autopilot": _flight_stack_parser,
}
PYTHONS = {"python", "python3", ".venv/bin/python", ".venv/bin/python3"}


def classify(argv: list[str]) -> tuple[str, list[str]] | None:
    """``(what, rest)`` for a command this test reads: what is a key of :data:`PROGRAMS`, or
    ``"script"`` (rest: the script's path), or ``"pytest"``; None for any other program."""
    prog = argv[0].removeprefix(".venv/bin/")
    if prog in ("tiltsitl", "tiltgcs"):
        return prog, argv[1:]
    if prog == "pytest" or (argv[0] in PYTHONS and argv[1:3] == ["-m", "pytest"]):
        return "pytest", argv[1:] if prog == "pytest" else argv[3:]
    if argv[0] in PYTHONS and len(argv) > 1:
        if argv[1] == "-m" and len(argv) > 2 and f"python -m {argv[2]}" in PROGRAMS:
            return f"python -m {argv[2]}", argv[3:]
        if re.match(r"^(bench|docs)/\S+\.py$", argv[1]):
            return "script", argv[1:]
    return None


def is_synopsis(argv: list[str]) -> bool:
    """The command holds a word the reader replaces (:data:`PLACEHOLDERS`), an ``[optional]`` part,
    an ``a|b`` alternative or ``...``."""
    for w in argv:
        if "[" in w or "]" in w or "|" in w or "..." in w:
            return True
        value = w.split("=", 1)[1] if w.startswith("--") and "=" in w else w
        if any(part in PLACEHOLDERS for part in re.split(r"[.:=,/]", value)):
            return True
    return False


def _subparsers(p: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(subs[0].choices) if subs else {}


def check_synopsis(parser: argparse.ArgumentParser, argv: list[str]) -> str | None:
    """A synopsis' command words are commands and every option it names is one of the command it
    is given to (or of a parent: ``tiltgcs --url`` before the command); None, or what is wrong."""
    chain = [parser]
    for w in argv:
        if w.startswith("-") and not re.match(r"^-\d", w):
            name = w.split("=", 1)[0]
            if not any(name in p._option_string_actions for p in chain):
                return f"{name}: no such option of `{chain[-1].prog}`"
            continue
        subs = _subparsers(chain[-1])
        if subs:
            if w in subs:
                chain.append(subs[w])
            elif not is_synopsis([w]):
                return f"{w}: not a command of `{chain[-1].prog}` ({', '.join(subs)})"
    return None


def command_words(parser: argparse.ArgumentParser, argv: list[str]) -> int:
    """How many of ``argv``'s first words name (sub)commands of ``parser``."""
    p, n = parser, 0
    for w in argv:
        subs = _subparsers(p)
        if w not in subs:
            break
        p, n = subs[w], n + 1
    return n


def is_mention(parser: argparse.ArgumentParser, argv: list[str]) -> bool:
    """``argv`` is a command or its options named in prose, not a line to run: command words
    alone (``tiltsitl campaign run``; none: the program itself), or command words and options
    with no value at all (``tiltsitl run --scenario``, ``tiltsitl fly --json``)."""
    rest = argv[command_words(parser, argv):]
    return all(w.startswith("-") for w in rest)


def parse(program: str, argv: list[str]) -> str | None:
    """Read ``argv`` with the program's real parser (nothing runs): None, or its error."""
    parser = PROGRAMS[program]()
    if is_synopsis(argv):
        return check_synopsis(parser, argv)
    err, out = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            parser.parse_args(argv)
    except SystemExit as exc:
        if exc.code not in (0, None):
            if is_mention(parser, argv):             # a name in prose: its words must still exist
                return check_synopsis(parser, argv)
            return err.getvalue().strip().splitlines()[-1] if err.getvalue().strip() else f"exit {exc.code}"
    return None


def _marker_names(expr: str) -> set[str]:
    return set(re.findall(r"[A-Za-z_]\w*", expr)) - {"and", "or", "not"}


def check_pytest(argv: list[str], markers: set[str]) -> str | None:
    """``-m EXPR`` names registered markers; ``tests/...py[::name]`` files exist."""
    for i, w in enumerate(argv):
        expr = argv[i + 1] if w == "-m" and i + 1 < len(argv) else w[2:] if w.startswith("-m") and len(w) > 2 else None
        if expr is not None:
            unknown = _marker_names(expr) - markers
            if unknown:
                return f"pytest -m {expr!r}: no such marker {', '.join(sorted(unknown))} (registered: " \
                       f"{', '.join(sorted(markers))})"
        path = w.split("::", 1)[0]
        if path.startswith("tests/") and not is_synopsis([path]) and not (ROOT / path).exists():
            return f"{path}: no such test file"
    return None


def check_command(argv: list[str], markers: set[str]) -> str | None:
    """None if the command ``argv`` (one of a line's segments) is sound or not one this test
    reads; else what is wrong."""
    kind = classify(argv)
    if kind is None:
        return None
    what, rest = kind
    if what == "script":
        path = rest[0]
        return None if (ROOT / path).is_file() else f"{path}: no such script"
    if what == "pytest":
        return check_pytest(rest, markers)
    return parse(what, rest)


def problems(text: str, markers: set[str]) -> Iterator[str]:
    for line in command_lines(text):
        for argv in segments(line):
            err = check_command(argv, markers)
            if err is not None:
                yield f"`{line}`: {err}"


# -- the scratch clone -------------------------------------------------------------------------

@pytest.fixture(scope="module")
def clone(tmp_path_factory) -> Path:
    """A folder that stands for a fresh clone after the quick start: the repository's top level
    linked into it (docs/, params/, bench/, ... so that ``-o docs/results.md`` or
    ``--airframe params/airframes/tandem.toml`` read as in the clone), and the files the pages'
    examples assume a user has made by then: ``mylaw.py`` and ``laws/mylaw.py`` (``tiltsitl controller
    new mylaw``, the README's and docs/extending.md's), ``square.csv`` (docs/extending.md's flight
    file) and ``flight.rrd`` (the demo's recording; ``tiltgcs view`` only checks that it exists when
    it parses)."""
    from sim.cli.main import main as tiltsitl

    where = tmp_path_factory.mktemp("clone")
    for entry in ROOT.iterdir():
        if entry.name not in (".git", "laws"):
            (where / entry.name).symlink_to(entry)
    (where / "laws").mkdir()
    with contextlib.redirect_stdout(io.StringIO()):
        for folder in (where, where / "laws"):
            assert tiltsitl(["controller", "new", "mylaw", "--dir", str(folder)]) == 0
    (where / "square.csv").write_text("t,n,e,d\n0,0,0,-2\n5,2,0,-2\n10,2,2,-2\n15,0,2,-2\n20,0,0,-2\n")
    (where / "flight.rrd").write_bytes(b"")
    return where


@pytest.fixture(scope="module")
def markers(pytestconfig) -> set[str]:
    return {line.split(":", 1)[0].split("(", 1)[0].strip() for line in pytestconfig.getini("markers")}


def _page_id(path: Path) -> str:
    return str(path.relative_to(ROOT))


@pytest.mark.parametrize("page", PAGES, ids=_page_id)
def test_relative_links_resolve(page):
    dead = [t for t in relative_links(page.read_text(encoding="utf-8")) if not (page.parent / t).exists()]
    assert not dead, f"{_page_id(page)}: dead relative links: {dead}"


@pytest.mark.parametrize("page", [p for p in PAGES if p.parent == ROOT / "docs" and p not in GENERATED]
                         + [ROOT / "README.md"], ids=_page_id)
def test_commands_shown_parse(page, clone, markers, monkeypatch):
    monkeypatch.chdir(clone)
    bad = list(problems(page.read_text(encoding="utf-8"), markers))
    assert not bad, f"{_page_id(page)}: commands that do not parse:\n" + "\n".join(bad)


#: the quick start's two commands and the first five things', as the README shows them (these parse, above)
README_COMMANDS = (".venv/bin/tiltsitl demo", ".venv/bin/pytest -q",
                   ".venv/bin/tiltsitl fly eight", ".venv/bin/tiltsitl run", ".venv/bin/tiltgcs status",
                   ".venv/bin/tiltgcs record flight.rrd", ".venv/bin/tiltgcs view flight.rrd",
                   ".venv/bin/tiltsitl campaign run", ".venv/bin/tiltsitl controller new mylaw",
                   ".venv/bin/tiltsitl fly eight --controller mylaw.py:Mylaw")


def test_the_readme_shows_the_first_five_things_as_commands():
    """The commands this test reads are found where the reader looks: the README's shell blocks."""
    blocks = [body for lang, body in FENCE.findall((ROOT / "README.md").read_text(encoding="utf-8"))
              if lang in SHELL_FENCES]
    shown = [" ".join(argv) for body in blocks for line in command_lines(f"```sh\n{body}```\n")
             for argv in segments(line)]
    for expected in README_COMMANDS:
        assert any(s.startswith(expected) for s in shown), (expected, shown)


def test_the_checks_catch_a_dead_link_and_a_bad_option(clone, markers, monkeypatch):
    """The checks above fail where they should: a planted dead link, unknown option, unknown
    command, bad value, missing script and unknown marker are each reported; a good line is not."""
    monkeypatch.chdir(clone)
    page = ("See [the guide](docs/no-such-page.md#top) and [ok](docs/cli.md), <https://example.org>.\n\n"
            "```sh\n.venv/bin/tiltsitl fly eight --no-such-option   # planted\n```\n\n"
            "`tiltgcs no-such-command`, `tiltsitl run --speed 1000`, `python bench/no_such.py`, "
            "`pytest -m nosuchmarker`, `tiltsitl fly eight --plot eight.png && tiltgcs status --json`, "
            "`tiltsitl run --no-such NAME`, `tiltsitl run --no-such-flag`; mentions: `tiltsitl run --scenario`, "
            "`tiltsitl campaign run`, `tiltgcs`.\n")
    assert relative_links(page) == ["docs/no-such-page.md", "docs/cli.md"]
    found = list(problems(page, markers))
    for planted in ("--no-such-option", "no-such-command", "--speed 1000", "bench/no_such.py", "nosuchmarker",
                    "--no-such NAME", "--no-such-flag"):
        assert any(planted in p for p in found), (planted, found)
    assert len(found) == 7, found                    # the good line and the mentions are not reported
