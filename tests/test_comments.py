"""Comments and names (docs/architecture.md §4): every repository path (``sim/world.py``,
``docs/equations.md``) and every module of the project (``sim.world.World``) a comment or
docstring names exists, each private helper name means one thing (it is defined in one module),
and a public name that nothing but the tests uses is marked as a diagnostic (its module's
``DIAGNOSTICS``) or deleted."""

from __future__ import annotations

import ast
import io
import re
import tokenize
from collections import Counter
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROJECT = ("autopilot", "sim", "gcs", "params")
SCANNED = PROJECT + ("tests", "bench")

#: a repository path: a top-level folder of the project and what follows it
PATH = re.compile(r"(?<![\w./-])(?:autopilot|sim|gcs|params|tests|bench|docs|\.ci)/[\w./*-]*")
#: a Markdown file, with or without its folders
MARKDOWN = re.compile(r"(?<![\w./-])(?:[\w.-]+/)*[\w-]+\.md\b")
#: a placeholder, not a path: ``docs/...py``, ``tests/x.py``, ``bench/X.py``, ``params/airframes/NAME.toml``
PLACEHOLDER = re.compile(r"\.\.\.|(?:^|/)[A-Za-z](?:\.\w+)?$|/[A-Z][A-Z0-9_]*(?:\.\w+)?$")
#: ``.md`` names that are files the code writes, not files of the repository: name -> where
WRITTEN = {"summary.md": "a campaign's summary table in its output folder (sim/campaign/results.py)"}


def _sources(pkgs) -> list[Path]:
    return sorted(p for pkg in pkgs for p in (ROOT / pkg).rglob("*.py"))


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def _comments_and_docstrings(text: str):
    """(line, text) of every comment and of every string that stands as a statement (module,
    class and function docstrings, attribute docstrings)."""
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        if tok.type == tokenize.COMMENT:
            yield tok.start[0], tok.string
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
            yield node.lineno, node.value.value


def _named_paths(text: str) -> list[str]:
    """The repository paths ``text`` names, without trailing punctuation and ``::name`` /
    ``:name`` suffixes."""
    out = []
    for m in list(PATH.finditer(text)) + list(MARKDOWN.finditer(text)):
        path = re.sub(r"(?:::?[\w.]+)+$", "", m.group(0)).rstrip(".,;:)'\"`")
        if path and not PLACEHOLDER.search(path) and path not in out:
            out.append(path)
    return out


def _exists(path: str) -> bool:
    if "*" in path:
        return any(ROOT.glob(path))
    if "/" not in path and path.endswith(".md"):
        return path in WRITTEN or (ROOT / path).exists() or (ROOT / "docs" / path).exists()
    return (ROOT / path).exists()


def _missing(text: str) -> list[str]:
    return [p for p in _named_paths(text) if not _exists(p)]


def test_the_path_finder_catches_a_bad_path():
    text = "# see docs/nowhere.md and ``sim/nothing.py::f``, also README.md, sim/inprocess/ and shared/design.md."
    assert _named_paths(text) == ["docs/nowhere.md", "sim/nothing.py", "sim/inprocess/", "README.md",
                                  "shared/design.md"]
    assert _missing(text) == ["docs/nowhere.md", "sim/nothing.py", "shared/design.md"]
    assert not _missing("docs/equations.md, `params/campaigns/*.toml`, BENCHMARKS.md, summary.md, "
                        "https://docs.rs/x/y, sim/world.py:World, bench/X.py, tests/x.py and docs/...py.")


def test_every_path_named_in_a_comment_or_docstring_exists():
    bad = []
    for path in _sources(SCANNED):
        for line, text in _comments_and_docstrings(path.read_text()):
            bad += [f"{_rel(path)}:{line}: {p}" for p in _missing(text)]
    assert not bad, bad


#: a module of the project named in dotted form, and what may follow it
DOTTED = re.compile(r"(?<![\w./-])(?:autopilot|sim|gcs|params)(?:\.\w+)+")


def _module_file(parts) -> Path | None:
    path = ROOT.joinpath(*parts)
    for f in (path.with_suffix(".py"), path / "__init__.py"):
        if f.is_file():
            return f
    return None


@cache
def _top_level_names(f: Path) -> frozenset[str]:
    names = set()
    for node in ast.parse(f.read_text()).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            for target in node.targets if isinstance(node, ast.Assign) else [node.target]:
                names |= {n.id for n in ast.walk(target) if isinstance(n, ast.Name)}
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names |= {a.asname or a.name.split(".")[0] for a in node.names}
    return frozenset(names)


def _unresolved(dotted: str) -> bool:
    """``pkg.module[.name...]``: the longest module prefix exists and the name after it is one
    of that module's top-level names (or a submodule)."""
    parts = dotted.split(".")
    k = len(parts)
    while k > 1 and _module_file(parts[:k]) is None:
        k -= 1
    f = _module_file(parts[:k])
    if f is None or (k == 1 and len(parts) > 1 and parts[1] not in _top_level_names(f)):
        return True
    return k < len(parts) and parts[k] not in _top_level_names(f)


def test_the_module_finder_catches_a_bad_module():
    assert [m for m in DOTTED.findall("``sim.world.World``, params.Airframe, autopilot.mavlink.hil.")
            if _unresolved(m.rstrip("."))] == []
    assert [m for m in DOTTED.findall("``sim.nowhere``, autopilot.core.no_such_name, params.Nothing")
            if _unresolved(m)] == ["sim.nowhere", "autopilot.core.no_such_name", "params.Nothing"]


def test_every_module_named_in_a_comment_or_docstring_exists():
    """A dotted name of the project (``sim.world.World``) names a module that exists and, after
    it, one of its top-level names."""
    bad = []
    for path in _sources(SCANNED):
        for line, text in _comments_and_docstrings(path.read_text()):
            bad += [f"{_rel(path)}:{line}: {m}" for m in DOTTED.findall(text) if _unresolved(m.rstrip("."))]
    assert not bad, bad


#: private top-level function names defined in more than one module, each with its reason
SHARED_PRIVATE_NAMES: dict[str, str] = {}


def test_a_private_helper_name_is_defined_in_one_module():
    """A ``_name`` defined at the top of two modules of the project reads as one helper: either
    it is one (shared from one place) or each gets a name for its own meaning."""
    where: dict[str, list[str]] = {}
    for path in _sources(PROJECT + ("bench",)):
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name.startswith("_") \
                    and not node.name.startswith("__"):
                where.setdefault(node.name, []).append(_rel(path))
    twice = {name: mods for name, mods in where.items() if len(mods) > 1 and name not in SHARED_PRIVATE_NAMES}
    assert not twice, twice


def _public_definitions(tree: ast.Module):
    """(name, the words it is referred to by) of a module's public functions, classes, constants
    and methods (``Class.method``); the names of one tuple assignment (an enumeration:
    ``A, B, C = range(3)``) are one definition, used when one of them is."""
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and not node.name.startswith("_"):
            yield node.name, (node.name,)
            if isinstance(node, ast.ClassDef):
                for sub in node.body:
                    if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef)) and not sub.name.startswith("_"):
                        yield f"{node.name}.{sub.name}", (sub.name,)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            for target in node.targets if isinstance(node, ast.Assign) else [node.target]:
                names = tuple(n.id for n in ast.walk(target) if isinstance(n, ast.Name) and not n.id.startswith("_"))
                if names and names != ("DIAGNOSTICS",):
                    yield "|".join(names), names


def _is_diagnostics(node: ast.stmt) -> bool:
    return isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "DIAGNOSTICS" for t in node.targets)


def _diagnostics(tree: ast.Module) -> tuple[str, ...]:
    for node in tree.body:
        if _is_diagnostics(node):
            return tuple(ast.literal_eval(node.value))
    return ()


def _without_diagnostics(text: str, tree: ast.Module) -> str:
    lines = text.splitlines()
    for node in tree.body:
        if _is_diagnostics(node):
            for i in range(node.lineno - 1, node.end_lineno):
                lines[i] = ""
    return "\n".join(lines)


def _words(paths) -> Counter:
    words: Counter = Counter()
    for path in paths:
        text = path.read_text(errors="replace")
        if path.suffix == ".py":
            text = _without_diagnostics(text, ast.parse(text))
        words.update(re.findall(r"[A-Za-z_]\w*", text))
    return words


@cache
def _project_and_test_words() -> tuple[Counter, Counter]:
    """Every word of the project (its sources, bench/, docs/ with its scripts, the README,
    BENCHMARKS.md, pyproject.toml, CI, the data files) and of the tests."""
    docs = [p for p in (ROOT / "docs").rglob("*") if p.is_file() and p.suffix in (".md", ".py", ".toml", ".csv")]
    data = [p for pkg in PROJECT for p in (ROOT / pkg).rglob("*.toml")]
    files = _sources(PROJECT + ("bench",)) + docs + data + [
        p for p in (ROOT / "README.md", ROOT / "BENCHMARKS.md", ROOT / "pyproject.toml", ROOT / ".ci" / "run")
        if p.exists()]
    return _words(files), _words(_sources(("tests",)))


def _unused_by_the_project():
    """(module, name, used by tests, marked) of each public name the project never refers to
    beyond its definitions."""
    project, tests = _project_and_test_words()
    defined: Counter = Counter()
    modules = []
    for path in _sources(PROJECT):
        tree = ast.parse(path.read_text())
        defs = list(_public_definitions(tree))
        for _, words in defs:
            defined.update(words)
        modules.append((_rel(path), defs, _diagnostics(tree)))
    for rel, defs, marked in modules:
        for name, words in defs:
            if all(project[w] <= defined[w] for w in words):
                yield rel, name, any(tests[w] for w in words), name in marked


def test_public_names_only_the_tests_use_are_marked_as_diagnostics():
    """A public function, class, constant or method that nothing of the project uses (sources,
    benchmarks, docs) is deleted, or, when it is a check or an inspection worth keeping for the
    tests and for users' own analysis, listed in its module's ``DIAGNOSTICS``."""
    unmarked = [f"{rel}: {name} ({'only the tests use it' if tested else 'nothing uses it'})"
                for rel, name, tested, marked in _unused_by_the_project() if not marked]
    assert not unmarked, unmarked


def test_each_diagnostic_exists_is_tested_and_is_not_used_by_the_project():
    unused = {(rel, name): tested for rel, name, tested, _ in _unused_by_the_project()}
    bad = []
    for path in _sources(PROJECT):
        tree = ast.parse(path.read_text())
        names = {name for name, _ in _public_definitions(tree)}
        for name in _diagnostics(tree):
            rel = _rel(path)
            if name not in names:
                bad.append(f"{rel}: DIAGNOSTICS names {name}, which it does not define")
            elif (rel, name) not in unused:
                bad.append(f"{rel}: {name} is used by the project: drop it from DIAGNOSTICS")
            elif not unused[(rel, name)]:
                bad.append(f"{rel}: {name} is a diagnostic no test uses: delete it")
    assert not bad, bad
