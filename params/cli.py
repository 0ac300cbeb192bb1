"""What both command lines (``tiltsitl``, ``tiltgcs``) share: a parser whose usage errors are one
line, the argument types that check numbers, ports and names at parse time, and the output-path
check that runs **before** any work (depends on nothing else of the project).

Conventions (docs/cli.md): a bad argument exits 2 with one line
``PROG: error: argument --x: ... (see `PROG --help`)``; ``--json`` prints JSON to stdout and
``--json-out FILE`` writes it to a file; ``-o/--output FILE`` names a command's main output file.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import re
import os
import sys
from pathlib import Path
from typing import Callable, Sequence

from params.errors import BadInput


class OutputPathError(BadInput):
    """An output file that cannot be written (found before the work that would fill it)."""


#: a value, not an option, though it starts with "-": a negative number, or a comma-separated
#: list that starts with one (``--home -33.87,151.21,58``, ``--wind -3,0,0``, ``-1e3``, ``-inf``)
NEGATIVE_VALUE = re.compile(r"^-(\d|\.\d)[\d.,eE+-]*$|^-(inf|nan)$", re.IGNORECASE)


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors are one line on stderr (exit 2); its
    sub-parsers are of the same class. A negative number (or a list starting with one) is a
    value (:data:`NEGATIVE_VALUE`)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_VALUE

    def error(self, message: str):          # noqa: D401 - argparse's hook
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def check_output(path: str | os.PathLike, what: str = "output", suffixes: Sequence[str] = ()) -> Path:
    """``path`` as a Path if a file can be written there: its directory exists and is writable,
    the path is not a directory, an existing file is writable and the suffix is one of
    ``suffixes`` (when given). :class:`OutputPathError` names what is wrong otherwise. Nothing is
    created."""
    p = Path(path)
    text = str(path)
    if not text:
        raise OutputPathError(f"{what}: empty file name")
    if suffixes and p.suffix.lower() not in suffixes:
        raise OutputPathError(f"{what} {text}: must end in {' or '.join(suffixes)}")
    if p.is_dir():
        raise OutputPathError(f"{what} {text}: is a directory")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise OutputPathError(f"{what} {text}: directory {parent} does not exist")
    if not parent.is_dir():
        raise OutputPathError(f"{what} {text}: {parent} is not a directory")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputPathError(f"{what} {text}: file is not writable")
    if not p.exists() and not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"{what} {text}: directory {parent} is not writable")
    reason = _cannot_create_in(parent)
    if reason is not None:
        raise OutputPathError(f"{what} {text}: cannot write in {parent} ({reason})")
    return p


def _cannot_create_in(directory: Path) -> str | None:
    """Why a file cannot be created in ``directory`` (None: it can): tried, not guessed from the
    mode bits, which let root "write" to a read-only mount or /proc. The writers replace their
    file from a temporary one beside it (``params.files.atomic_write``): that is what is tried."""
    import tempfile

    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tiltsitl-probe-")
    except OSError as exc:
        return exc.strerror or str(exc)
    os.close(fd)
    os.unlink(tmp)
    return None


def check_output_dir(path: str | os.PathLike, what: str = "output directory") -> Path:
    """``path`` as a Path if a directory can be there: it is one (and files can be created in
    it), or its nearest existing ancestor is a directory where it can be created. Nothing is
    created. :class:`OutputPathError` names what is wrong otherwise."""
    p = Path(path)
    text = str(path)
    if not text:
        raise OutputPathError(f"{what}: empty name")
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{what} {text}: exists and is not a directory")
    base = p
    while not base.exists():
        base = base.parent
    if not base.is_dir():
        raise OutputPathError(f"{what} {text}: {base} is not a directory")
    reason = _cannot_create_in(base)
    if reason is not None:
        where = "in it" if base == p else f"under {base}"
        raise OutputPathError(f"{what} {text}: cannot write {where} ({reason})")
    return p


def output_file(*suffixes: str) -> Callable[[str], str]:
    """Argument type: a writable output file (:func:`check_output`), ``-`` for stdout allowed
    when no suffix is required."""
    def parse(text: str) -> str:
        if text == "-" and not suffixes:
            return text
        try:
            check_output(text, "file", suffixes)
        except OutputPathError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        return text
    parse.__name__ = "output file"
    return parse


def input_file(text: str) -> str:
    """Argument type: an existing, readable regular file."""
    p = Path(text)
    if not p.exists():
        raise argparse.ArgumentTypeError(f"no such file: {text}")
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a directory")
    if not os.access(p, os.R_OK):
        raise argparse.ArgumentTypeError(f"{text} is not readable")
    return text


def signing_key(text: str) -> str:
    """Argument type: a readable MAVLink 2 signing key file (``params.signing``); the path."""
    from params.signing import KeyFileError, read_key

    input_file(text)
    try:
        read_key(text)
    except KeyFileError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def fault_text(text: str):
    """Argument type: an actuator fault, ``ACTUATOR N FAULT [VALUE] at T`` (``params.faults``)."""
    from params.faults import FaultError, parse_fault

    try:
        return parse_fault(text)
    except FaultError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def parameter_assignment(text: str) -> tuple[str, float]:
    """Argument type: ``NAME=VALUE``, a flight-stack parameter of ``params/parameters.toml``
    (any group), the value checked against its declaration; or a name of the same form (1-16 of
    A-Z, 0-9, _) that only the law knows (a law's own parameters are declared beside it: the
    command checks them against the law it flies, before any work)."""
    return _assignment(text, None, "NAME")


def _assignment(text: str, groups, what: str) -> tuple[str, float]:
    from params.parameters import ParameterError, load_parameter_specs

    specs = {s.name: s for g, ss in load_parameter_specs().items() if groups is None or g in groups for s in ss}
    name, eq, value = text.partition("=")
    if eq and groups is None and name.strip().upper() not in specs and re.fullmatch(r"[A-Z][A-Z0-9_]{0,15}",
                                                                                     name.strip().upper()):
        try:
            number = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name.strip().upper()}: {value.strip()!r} is not a number") from None
        if not math.isfinite(number):
            raise argparse.ArgumentTypeError(f"{name.strip().upper()}: {value.strip()!r} is not finite")
        return name.strip().upper(), number           # a law's parameter: checked against its declaration later
    if not eq or name.strip().upper() not in specs:
        known = ", ".join(sorted(specs)) if groups is not None else "see `tiltsitl controller list --params`"
        raise argparse.ArgumentTypeError(f"expected {what}=VALUE with {what} a parameter ({known}), got {text!r}")
    spec = specs[name.strip().upper()]
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{spec.name}: {value.strip()!r} is not a number") from None
    try:
        return spec.name, spec.check(number)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def number(lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False,
           integer: bool = False) -> Callable[[str], float]:
    """Argument type: a finite number in [lo, hi] (``(lo, hi]`` with ``lo_open``); a whole one
    with ``integer``."""
    def parse(text: str):
        try:
            v = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"not a{' whole' if integer else ''} number: {text!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
        lo_ok = v > lo if lo_open else v >= lo
        if not (lo_ok and v <= hi):
            if lo_open and hi == math.inf and lo == 0:
                raise argparse.ArgumentTypeError(f"must be positive, got {text}")
            left = "(" if lo_open else "["
            raise argparse.ArgumentTypeError(f"must be in {left}{lo:g}, {hi:g}], got {text}")
        return v
    parse.__name__ = "whole number" if integer else "number"
    return parse


positive = number(0.0, lo_open=True)
port = number(1, 65535, integer=True)
seed = number(0, 2**63 - 1, integer=True)        #: a numpy SeedSequence entropy


def check_home(lat_deg: float, lon_deg: float, alt_m: float, yaw_deg: float = 0.0) -> tuple[float, float, float]:
    """A home ``(lat, lon, alt)``; BadInput naming the bad value otherwise. Latitudes beyond
    +-85 deg are refused: the flat-earth projection's east axis degenerates at the poles."""
    for name, v, lo, hi in (("latitude", lat_deg, -85.0, 85.0), ("longitude", lon_deg, -180.0, 180.0),
                            ("altitude", alt_m, -500.0, 10000.0), ("yaw", yaw_deg, -360.0, 360.0)):
        if not (math.isfinite(v) and lo <= v <= hi):
            raise BadInput(f"home {name} must be in [{lo:g}, {hi:g}], got {v!r}")
    return float(lat_deg), float(lon_deg), float(alt_m)


def home(text: str) -> tuple[float, ...]:
    """Argument type: ``LAT,LON,ALT[,YAW]`` (degrees, metres AMSL, degrees): PX4's
    ``PX4_HOME_LAT/LON/ALT`` and the vehicle's start heading."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not LAT,LON,ALT[,YAW] numbers: {text!r}") from None
    if len(values) not in (3, 4):
        raise argparse.ArgumentTypeError(f"needs LAT,LON,ALT or LAT,LON,ALT,YAW, got {text!r}")
    try:
        check_home(*values)
    except BadInput as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return tuple(values) if len(values) == 4 else (*values, 0.0)


def vector3(limit: float, what: str, axes: str = "N,E,D") -> Callable[[str], tuple[float, float, float]]:
    """Argument type: three finite numbers (``axes`` names them: ``N,E,D`` world, ``X,Y,Z`` body),
    each within +-``limit``."""
    names = axes.split(",")

    def parse(text: str) -> tuple[float, float, float]:
        try:
            values = tuple(float(v) for v in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what}: not {axes} numbers: {text!r}") from None
        if len(values) != 3:
            raise argparse.ArgumentTypeError(f"{what}: needs three values {axes}, got {text!r}")
        for axis, v in zip(names, values):
            if not (math.isfinite(v) and abs(v) <= limit):
                raise argparse.ArgumentTypeError(f"{what} {axis} must be finite and within +-{limit:g}, got {v!r}")
        return values
    parse.__name__ = what
    return parse


def choice(names: Sequence[str], what: str) -> Callable[[str], str]:
    """Argument type: one of ``names`` (the message lists them); unlike ``choices=`` it keeps
    the help line short."""
    names = list(names)

    def parse(text: str) -> str:
        if text not in names:
            raise argparse.ArgumentTypeError(f"unknown {what} {text!r} (one of: {', '.join(names)})")
        return text
    parse.__name__ = what
    return parse


def warn_deprecated(prog: str, old: str, new: str) -> None:
    """One stderr line for an option kept as a deprecated alias for one release."""
    print(f"{prog}: warning: {old} is deprecated and will be removed in the next release; use {new}",
          file=sys.stderr)


# -- the JSON convention ------------------------------------------------------------------------

def add_json(p: argparse.ArgumentParser, what: str, legacy_file: bool = False) -> None:
    """``--json`` (``what`` as JSON on stdout; the human text then goes to stderr) and
    ``--json-out FILE``. ``legacy_file``: ``--json FILE`` is also
    accepted, as the deprecated spelling of ``--json-out FILE`` (with a warning)."""
    if legacy_file:
        p.add_argument("--json", nargs="?", const=True, default=False, metavar="FILE",
                       help=f"print {what} as JSON on stdout (the text goes to stderr); "
                            "`--json FILE` is the deprecated spelling of --json-out FILE")
    else:
        p.add_argument("--json", action="store_true",
                       help=f"print {what} as JSON on stdout (the text goes to stderr)")
    p.add_argument("--json-out", type=output_file(), metavar="FILE",
                   help=f"also write {what} as JSON to FILE")


def resolve_json(args: argparse.Namespace, prog: str) -> None:
    """After parsing, before any work: turn the deprecated ``--json FILE`` into ``--json-out``
    (its path checked like ``--json-out``'s; :class:`OutputPathError` otherwise)."""
    value = getattr(args, "json", None)
    if isinstance(value, str):
        warn_deprecated(prog, "--json FILE", "--json-out FILE")
        if getattr(args, "json_out", None):
            raise OutputPathError("give either --json FILE or --json-out FILE, not both")
        check_output(value, "--json")
        args.json_out, args.json = value, False


def json_mode(args: argparse.Namespace) -> bool:
    """True when the command prints its JSON document on stdout."""
    return getattr(args, "json", False) is True


def emit_json(args: argparse.Namespace, doc, stdout=None) -> None:
    """Print ``doc`` on ``stdout`` (default: the real one) with ``--json``, write it atomically
    to ``--json-out`` (and say so)."""
    import json

    if json_mode(args):
        out = stdout or getattr(args, "stdout", None) or sys.stdout
        out.write(json.dumps(doc, indent=2) + "\n")
        out.flush()
    path = getattr(args, "json_out", None)
    if path:
        write_json_atomic(path, doc)
        print(f"wrote {path}")


def write_json_atomic(path: str, doc) -> None:
    """``doc`` as indented JSON in ``path``, atomically (``params.files.atomic_write``)."""
    import json

    from params.files import atomic_write

    atomic_write(path, lambda fh: json.dump(doc, fh, indent=2))


def airframe(text: str) -> str:
    """Argument type: a shipped airframe name or an airframe file that loads (the loader's
    message, on one line, otherwise)."""
    from params.airframe import AirframeError, load_airframe

    try:
        load_airframe(text)
    except AirframeError as exc:
        raise argparse.ArgumentTypeError(" ".join(str(exc).split())) from None
    return text


# -- stopping -----------------------------------------------------------------------------------

class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like a Ctrl-C: the command closes its files and exits
    (143) instead of dying with them half written."""


@contextlib.contextmanager
def stop_signals_held():
    """A block that a Ctrl-C or a SIGTERM does not cut short (closing a file and renaming it
    onto the user's: cut between the two, the new file is lost): a signal that arrives in the
    block is held and delivered, to the handler that was there, when the block ends. Outside
    the main thread (where no handler can be set) the block runs as it is."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []

    def hold(signum, frame):
        held.append(signum)
    old = {s: signal.signal(s, hold) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if held:
            handler = old[held[0]]
            if callable(handler):
                handler(held[0], None)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(held[0])


def handle_stop_signals() -> None:
    """For a command's process: SIGTERM raises :class:`Terminated` (when nobody handles it yet),
    and a Ctrl-C that lands inside a C callback (numba compiling a kernel: Python can only print
    "Exception ignored" and drop it) is delivered again to the main thread a moment later,
    instead of a traceback and a lost interrupt."""
    import _thread
    import signal
    import threading

    def term(signum, frame):
        raise Terminated()
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, term)
    default_hook = sys.unraisablehook

    def unraisable(hook_args):
        if isinstance(hook_args.exc_value, KeyboardInterrupt):
            threading.Timer(0.05, _thread.interrupt_main).start()
            return
        default_hook(hook_args)
    sys.unraisablehook = unraisable
