"""The ``--controller LAW`` and ``SCENARIO`` arguments every command that flies shares: their
types (checked at parse time) and help (from the laws' declarations and the references)."""

from __future__ import annotations

import argparse

from params.errors import BadInput


def law_spec(text: str) -> str:
    """Argument type of ``--controller``: a law spec (a registered name, ``FILE.py:Class``,
    ``package.module:Class``) that loads and keeps the contract, checked at parse time (a missing
    file, an import error with its line, no such class: one line, exit 2). A file's spec comes back
    with its absolute path (the launcher's children and a campaign's workers load the same)."""
    from autopilot.control import LawError, load_law

    try:
        info = load_law(text)
    except LawError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return info.spec if info.source.kind == "file" else text


def law_help(default: str | None = "geometric") -> str:
    """The ``--controller`` help: the registered laws with their one-line descriptions (from
    their declarations) and the forms a user's law takes."""
    from autopilot.control import registered

    laws = "; ".join(f"{name}: {info.description}" for name, info in registered().items())
    return (f"the control law: a registered name ({laws}), or your own as FILE.py:Class or package.module:Class "
            "(`tiltsitl controller new` writes one)" + ("" if default is None else f" (default: {default})"))


def scenario_spec(text: str) -> str:
    """Argument type of a scenario: a built-in reference, ``FILE.csv`` or ``FILE.py:NAME`` /
    ``package.module:NAME`` (``autopilot.references.build_reference``), checked at parse time; a
    file's path comes back absolute (the launcher's children read the same file)."""
    import os

    from autopilot.plugins import is_path_spec
    from autopilot.references import build_reference

    try:
        build_reference(text)
    except BadInput as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if text.lower().endswith(".csv"):
        return os.path.abspath(text)
    if ":" in text and is_path_spec(text):
        head, _, name = text.rpartition(":")
        return f"{os.path.abspath(head)}:{name}"
    return text


def scenario_help() -> str:
    from autopilot.names import REFERENCE_NAMES

    return (f"a reference flight: {', '.join(REFERENCE_NAMES)}; a flight file FILE.csv (t,n,e,d[,yaw_deg[,roll_deg,"
            "pitch_deg]], as `tiltgcs fly FILE.csv`); or your own FILE.py:NAME / package.module:NAME (an "
            "autopilot.references.Reference, or a function returning one)")


def bounds_epilog() -> str:
    """The scenarios' tracking bounds (``autopilot.references.Bounds``) as ``fly --help`` shows
    them: imported when the help is shown, not when the parser is built."""
    from autopilot.references import DEFAULT_BOUNDS, REFERENCES

    rows = [(name, build().bounds) for name, build in REFERENCES.items()] + [("(a file, your own)", DEFAULT_BOUNDS)]
    lines = ["verdict: stable within the scenario's tracking bounds (position error max, attitude error max, "
             "last second's position error max); degraded: a bound exceeded; lost: diverged, hit the ground or "
             "the law failed (docs/verdicts.md). Bounds:"]
    lines += [f"  {name:<18} {b.pos_err_max_m:>4g} m  {b.att_err_max_deg:>3g} deg  final {b.final_pos_err_m:g} m"
              for name, b in rows]
    return "\n".join(lines)


def lazy_help(parser, action, text) -> None:
    """Give ``action`` (an argument of ``parser``) the help ``text()`` when the parser's help is
    formatted: :func:`law_help` loads every registered law, which a command that only runs (every
    ``tiltsitl run``) should not pay for."""
    format_help = parser.format_help

    def with_help() -> str:
        if callable(getattr(action, "lazy_help", None)):
            action.help = action.lazy_help()
            action.lazy_help = None
        return format_help()
    action.lazy_help = text
    parser.format_help = with_help


def lazy_epilog(parser, text) -> None:
    """Give ``parser`` the epilog ``text()`` when its help is formatted: each line wrapped on
    its own, indented lines (a table's rows) kept as written."""
    import argparse
    import textwrap

    class _Formatter(argparse.HelpFormatter):
        def _fill_text(self, text, width, indent):
            return "\n".join(line if line.startswith(" ") else textwrap.fill(line, width, initial_indent=indent,
                                                                            subsequent_indent=indent)
                             for line in text.splitlines())

    parser.formatter_class = _Formatter
    format_help = parser.format_help

    def with_epilog() -> str:
        if parser.epilog is None:
            parser.epilog = text()
        return format_help()
    parser.format_help = with_epilog
