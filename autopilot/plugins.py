"""Loading a user's code: ``FILE.py:NAME`` (a Python file anywhere) or ``package.module:NAME`` (an
importable module), for every extension point that takes one (control laws,
``autopilot.control.registry``; reference flights, ``autopilot.references``).

A file is loaded as a module of its own, named by its path and the SHA-256 of its text (the same
code at another path is another module: tracebacks and law faults name that path's lines). Its
:class:`Source` keeps the path, the SHA-256 and the text, so a campaign's plan carries the code to
its workers (a Dask cluster's too) and each loads exactly it. Every failure is one
:class:`PluginError` line: a missing file, an import error with its file and line, no such name.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import linecache
import sys
from dataclasses import dataclass, field
from pathlib import Path

from params.errors import BadInput


class PluginError(BadInput):
    """A user's code that cannot be loaded (one line: what, where)."""


@dataclass(frozen=True)
class Source:
    """Where code came from: ``kind`` ``builtin``, ``entry point``, ``module`` or ``file``;
    ``spec`` what loads it again; for a file its resolved ``path``, ``sha256`` and ``text``."""

    kind: str
    spec: str
    path: str | None = None
    sha256: str | None = None
    text: str | None = field(default=None, repr=False, compare=False)

    def describe(self) -> str:
        if self.kind == "file":
            return f"{self.path} (sha256 {self.sha256[:12]})"
        return f"{self.kind} {self.spec}"

    def as_dict(self) -> dict:
        out = {"kind": self.kind, "spec": self.spec}
        if self.kind == "file":
            out.update(path=self.path, sha256=self.sha256)
        return out


def is_path_spec(spec: str) -> bool:
    """Whether ``spec`` names a file (``FILE.py:NAME``, or a path) rather than a module or a name."""
    head = spec.rpartition(":")[0] if ":" in spec else spec
    return head.endswith(".py") or "/" in head or "\\" in head


def split_spec(spec: str, what: str) -> tuple[str, str]:
    """(file or module, name) of ``X:NAME``; PluginError when it is not that form."""
    head, _, name = spec.rpartition(":")
    if not head or not name.isidentifier():
        raise PluginError(f"{what} {spec!r}: expected FILE.py:NAME or package.module:NAME (a Python name after "
                          "the colon)")
    return head, name


def load_module(spec: str, head: str, what: str, text: str | None = None, sha256: str | None = None):
    """(the module, its :class:`Source`) of ``head``, a file path or a module name; ``spec`` and
    ``what`` name it in the errors. ``text``/``sha256``: a file's code as a plan carries it."""
    if is_path_spec(head):
        return _load_file(spec, head, what, text, sha256)
    try:
        return importlib.import_module(head), Source("module", spec)
    except ModuleNotFoundError as exc:
        if exc.name and head.startswith(exc.name):
            raise PluginError(f"{what} {spec!r}: no module {head!r} (not installed, not on the path)") from None
        raise PluginError(f"{what} {spec!r}: importing {head} failed: {where(exc)}") from None
    except Exception as exc:            # noqa: BLE001 - any error in a user's module is reported, one line
        raise PluginError(f"{what} {spec!r}: importing {head} failed: {where(exc)}") from None


def where(exc: BaseException) -> str:
    """``file:line: Type: message`` of the innermost frame of ``exc`` (a SyntaxError's own line)."""
    if isinstance(exc, SyntaxError):
        return f"{exc.filename}:{exc.lineno}: SyntaxError: {exc.msg}"
    tb = exc.__traceback__
    last = None
    while tb is not None:
        last = tb
        tb = tb.tb_next
    loc = "" if last is None else f"{last.tb_frame.f_code.co_filename}:{last.tb_lineno}: "
    return f"{loc}{type(exc).__name__}: {exc}"


def _load_file(spec: str, head: str, what: str, text: str | None, sha256: str | None):
    path = Path(head).expanduser()
    if text is None:
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise PluginError(f"{what} {spec!r}: no file {head}") from None
        except OSError as exc:
            raise PluginError(f"{what} {spec!r}: cannot read {head}: {exc.strerror}") from None
        digest = hashlib.sha256(data).hexdigest()
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            raise PluginError(f"{what} {spec!r}: {head} is not UTF-8 Python source") from None
        if sha256 is not None and digest != sha256:
            raise PluginError(f"{what} {spec!r}: {head} has changed (sha256 {digest[:12]}, the plan's "
                              f"{sha256[:12]})")
    else:
        digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
        if sha256 is not None and digest != sha256:
            raise PluginError(f"{what} {spec!r}: the code carried does not match its sha256")
    resolved = str(path.resolve())
    # one module per (path, code): the same code at another path is another module (its lines,
    # in tracebacks and law faults, are that path's)
    name = f"tiltsitl_user_{_safe(path.stem)}_{hashlib.sha256((resolved + digest).encode()).hexdigest()[:12]}"
    source = Source("file", f"{resolved}:{spec.rpartition(':')[2]}", resolved, digest, text)
    if name in sys.modules:
        return sys.modules[name], source
    try:
        code = compile(text, resolved, "exec")
    except SyntaxError as exc:
        raise PluginError(f"{what} {spec!r}: {where(exc)}") from None
    # the lines for tracebacks and the in-flight fault's source line, even where the file is not
    linecache.cache[resolved] = (len(text), None, text.splitlines(True), resolved)
    mod_spec = importlib.util.spec_from_loader(name, loader=None, origin=resolved)
    module = importlib.util.module_from_spec(mod_spec)
    module.__file__ = resolved
    sys.modules[name] = module
    try:
        exec(code, module.__dict__)
    except Exception as exc:            # noqa: BLE001 - a user's module: reported with its file and line
        del sys.modules[name]
        raise PluginError(f"{what} {spec!r}: loading {head} failed: {where(exc)}") from None
    return module, source


def is_user_module(name: str) -> bool:
    """Whether ``name`` is a module :func:`load_module` made of a file."""
    return name.startswith("tiltsitl_user_")


def _safe(stem: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in stem)
