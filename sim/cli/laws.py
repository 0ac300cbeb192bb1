"""The ``--controller LAW`` argument every command that flies a law shares: its type (checked at
parse time) and its help (from the laws' declarations)."""

from __future__ import annotations

import argparse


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
