"""Canonical JSON, file hashing, code versions (import closures) and artifact keys."""

from __future__ import annotations

import ast
import fnmatch
import hashlib
import importlib.util
import json
import math
import os
import re
import sys
import threading
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

_CHUNK = 1 << 20


def _normalise(obj: Any) -> Any:
    """Turn obj into plain JSON types with a single spelling for each value."""
    if hasattr(obj, "model_dump"):  # pydantic models
        return _normalise(obj.model_dump(mode="json"))
    if isinstance(obj, Mapping):
        return {str(k): _normalise(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_normalise(v) for v in obj]
    if isinstance(obj, float):
        if not math.isfinite(obj):
            raise ValueError(f"non-finite float {obj!r} cannot be hashed canonically")
        return int(obj) if obj.is_integer() and abs(obj) < 2**53 else obj
    if isinstance(obj, Path):
        return str(obj)
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    raise TypeError(f"cannot canonicalise object of type {type(obj).__name__}")


def canonical_json(obj: Any) -> str:
    """Deterministic JSON: sorted keys, no whitespace, UTF-8, integral floats written as ints."""
    return json.dumps(_normalise(obj), sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: str | Path, fs: Any = None) -> str:
    """sha256 of a local file, or of a file on an fsspec filesystem when ``fs`` is given."""
    h = hashlib.sha256()
    opener = fs.open if fs is not None else open
    with opener(str(path), "rb") as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


LARGE_FILE_BYTES = 64 << 20


def file_fingerprint(path: str | Path) -> str:
    """Content fingerprint of an input file: sha256 below 64 MiB, else size + mtime (hashing GBs
    of mocap on every run would cost more than the stage)."""
    p = Path(path)
    st = p.stat()
    if st.st_size <= LARGE_FILE_BYTES:
        return "sha256:" + sha256_file(p)
    return f"stat:{st.st_size}:{st.st_mtime_ns}"


def _module_files(name: str) -> list[Path]:
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None and not spec.submodule_search_locations:
        raise ModuleNotFoundError(f"code module {name!r} not found (listed in a StageSpec.code_modules)")
    if spec.submodule_search_locations:  # a package: every .py below it
        files: list[Path] = []
        for loc in spec.submodule_search_locations:
            files.extend(p for p in Path(loc).rglob("*.py") if "__pycache__" not in p.parts)
        return sorted(files)
    return [Path(spec.origin)]


def code_version(modules: Iterable[str]) -> str:
    """Hash of the source of the given modules/packages (file names + contents), order-independent."""
    h = hashlib.sha256()
    for name in sorted(set(modules)):
        for path in _module_files(name):
            h.update(f"{name}:{path.name}:".encode())
            h.update(hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()[:16]


# --------------------------------------------------------------------------- import closures
_DOTTED = re.compile(r"[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)+")


@dataclass(frozen=True)
class ModuleSource:
    """One module of an import closure: its file (None for a namespace package) and source digest."""

    name: str
    path: Path | None
    is_package: bool
    digest: str  # sha256 of the source bytes ("" for a namespace package)


def _prefixes(dotted: str) -> list[str]:
    parts = dotted.split(".")
    return [".".join(parts[: i + 1]) for i in range(len(parts))]


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


_BODIES = ("body", "orelse", "finalbody", "handlers", "cases")  # statement lists (and except/case bodies)


def _import_candidates(
    source: bytes, module: str, is_package: bool, filename: str, tops: frozenset[str]
) -> tuple[str, ...]:
    """Dotted names under ``tops`` that a module may import: ``import``/``from ... import`` anywhere
    (inside functions too; ``if TYPE_CHECKING:`` bodies excluded), relative ones made absolute, plus
    string constants that are such dotted names (``importlib.import_module("a.b")``, lazy-export
    tables). Unresolvable names are dropped later (``from pkg import attr`` yields ``pkg.attr``)."""
    tree = ast.parse(source, filename=filename)
    package = module.split(".") if is_package else module.split(".")[:-1]
    out: set[str] = set()
    stack: list[ast.AST] = list(tree.body)
    while stack:  # statements only: imports cannot hide in expressions
        node = stack.pop()
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)  # type-only imports never run
            continue
        if isinstance(node, ast.Import):
            for alias in node.names:
                out.update(_prefixes(alias.name))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                keep = len(package) - (node.level - 1)
                if keep <= 0:
                    continue  # beyond the top-level package: fails at import time anyway
                base = ".".join(package[:keep] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            out.update(_prefixes(base))
            out.update(f"{base}.{a.name}" for a in node.names if a.name != "*")
        for field_name in _BODIES:
            children = getattr(node, field_name, None)
            if isinstance(children, list):
                stack.extend(children)
    quoted = re.compile(rb"[\"'](?:" + b"|".join(re.escape(t.encode()) for t in sorted(tops)) + rb")\.")
    if quoted.search(source):  # only then walk every expression for string constants
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Constant)
                and isinstance(node.value, str)
                and _DOTTED.fullmatch(node.value)
            ):
                out.update(_prefixes(node.value))
    return tuple(sorted(n for n in out if n.split(".")[0] in tops))


# (module, is_package, source digest, tops) -> candidates: a process parses each source version once
_CANDIDATES: dict[tuple[str, bool, str, frozenset[str]], tuple[str, ...]] = {}
# One parse at a time: CPython 3.11's AST constructor keeps its recursion depth in interpreter-wide state,
# so two threads parsing at once (two pipeline runs in one process) can fail with "SystemError: AST
# constructor recursion depth mismatch" (python/cpython gh-106905). Parsing is cached, so the lock is cheap.
_PARSE_LOCK = threading.Lock()


def _cached_candidates(
    source: bytes, digest: str, module: str, is_package: bool, filename: str, tops: frozenset[str]
) -> tuple[str, ...]:
    key = (module, is_package, digest, tops)
    with _PARSE_LOCK:
        if key not in _CANDIDATES:
            _CANDIDATES[key] = _import_candidates(source, module, is_package, filename, tops)
        return _CANDIDATES[key]


class _Resolver:
    """Finds module sources from folder listings, importing nothing; one per closure computation
    (listings are not kept across calls, so added or removed files are always seen)."""

    def __init__(self) -> None:
        self._listings: dict[str, dict[str, bool]] = {}

    def _entries(self, folder: str) -> dict[str, bool]:
        """Names in ``folder`` -> whether each is a directory."""
        if folder not in self._listings:
            try:
                with os.scandir(folder) as it:
                    self._listings[folder] = {e.name: e.is_dir() for e in it}
            except OSError:
                self._listings[folder] = {}
        return self._listings[folder]

    @staticmethod
    def _top(top: str) -> tuple[str | None, tuple[str, ...]] | None:
        try:
            spec = importlib.util.find_spec(top)
        except (ImportError, ValueError):  # ValueError: a module without __spec__ (e.g. __main__)
            return None
        if spec is None:
            return None
        origin = spec.origin if spec.origin and spec.origin.endswith(".py") else None
        if spec.submodule_search_locations is not None:
            return origin, tuple(spec.submodule_search_locations)
        return (origin, ()) if origin else None

    def locate(self, name: str) -> tuple[Path | None, tuple[Path, ...]] | None:
        """``(source file, package folders)``: a plain module has no folders, a namespace package no
        file; None when ``name`` has no Python source."""
        top, *rest = name.split(".")
        found = self._top(top)
        if found is None:
            return None
        if not rest:
            return (Path(found[0]) if found[0] else None), tuple(Path(f) for f in found[1])
        folders = found[1]
        for part in rest[:-1]:
            folders = tuple(os.path.join(f, part) for f in folders if self._entries(f).get(part) is True)
        last = rest[-1]
        for f in folders:  # import order: regular package, then module, then namespace package
            entries = self._entries(f)
            if entries.get(last) is True and self._entries(os.path.join(f, last)).get("__init__.py") is False:
                return Path(f, last, "__init__.py"), (Path(f, last),)
            if entries.get(f"{last}.py") is False:
                return Path(f, f"{last}.py"), ()
        namespace = tuple(Path(f, last) for f in folders if self._entries(f).get(last) is True)
        return (None, namespace) if namespace else None

    def source(self, name: str) -> tuple[Path | None, bool] | None:
        found = self.locate(name)
        return None if found is None else (found[0], bool(found[1]))


def find_module_source(name: str) -> tuple[Path | None, bool] | None:
    """``(source file, is_package)`` of a module without importing it; ``(None, True)`` for a
    namespace package; None when there is no Python source for ``name``."""
    return _Resolver().source(name)


def _root_source(name: str, resolver: _Resolver) -> tuple[Path | None, bool] | None:
    """Source of a closure root: the file of the imported module when there is one (a plugin loaded
    from a file: the code that actually runs), else found by name."""
    mod = sys.modules.get(name)
    file = getattr(mod, "__file__", None)
    if file and str(file).endswith(".py"):
        return Path(file), hasattr(mod, "__path__")
    return resolver.source(name)


def _matches(name: str, patterns: Iterable[str]) -> bool:
    return any(fnmatch.fnmatchcase(name, p) for p in patterns)


def import_closure(
    roots: Iterable[str],
    packages: Iterable[str],
    exclude: Iterable[str] = (),
    source_overrides: Mapping[str, str | bytes] | None = None,
    root_files: Mapping[str, Path] | None = None,
) -> dict[str, ModuleSource]:
    """Modules reachable from ``roots`` by imports, restricted to the top-level ``packages``.

    A module brings in its parent packages (their ``__init__`` runs first) and everything its source
    imports (see ``_import_candidates``); a name matching an fnmatch pattern of ``exclude`` is left
    out and not followed. Roots are always included, even outside ``packages`` (``root_files`` names
    the file of a root that its name does not locate, e.g. a pytest conftest). ``source_overrides``
    (module name -> source) stands in for files, e.g. to see what an edit would do. Parsed imports are
    cached per process by source digest, so a call re-reads and re-hashes files but parses only edits.
    """
    tops = frozenset(packages)
    excluded = tuple(exclude)
    overrides = {k: v.encode() if isinstance(v, str) else v for k, v in (source_overrides or {}).items()}
    resolver = _Resolver()
    out: dict[str, ModuleSource] = {}
    root_set = set(roots)
    seen: set[str] = set()
    todo = sorted(root_set)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        is_root = name in root_set
        if not is_root and (name.split(".")[0] not in tops or _matches(name, excluded)):
            continue
        found: tuple[Path | None, bool] | None
        if is_root and root_files and name in root_files:
            found = Path(root_files[name]), Path(root_files[name]).name == "__init__.py"
        else:
            found = _root_source(name, resolver) if is_root else resolver.source(name)
        if found is None:
            if is_root:
                raise ModuleNotFoundError(f"no Python source for module {name!r}")
            continue  # `from pkg import attr`: an attribute, not a module
        path, is_pkg = found
        todo.extend(_prefixes(name)[:-1])
        if path is None:  # namespace package: no code of its own
            out[name] = ModuleSource(name, None, True, "")
            continue
        source = overrides[name] if name in overrides else path.read_bytes()
        digest = sha256_bytes(source)
        out[name] = ModuleSource(name, path, is_pkg, digest)
        todo.extend(_cached_candidates(source, digest, name, is_pkg, str(path), tops))
    return dict(sorted(out.items()))


def package_modules(name: str) -> list[str]:
    """``name`` itself, and for a package every module with source below it (dotted names)."""
    resolver = _Resolver()
    found = resolver.locate(name)
    if found is None:
        if _root_source(name, resolver) is None:
            raise ModuleNotFoundError(f"no Python source for module {name!r}")
        return [name]
    out = {name}
    for folder in found[1]:
        for p in folder.rglob("*.py"):
            if "__pycache__" in p.parts:
                continue
            rel = p.relative_to(folder).with_suffix("").parts
            out.add(".".join((name, *(rel[:-1] if rel[-1] == "__init__" else rel))))
    return sorted(out)


def closure_version(closure: Mapping[str, ModuleSource]) -> str:
    """16-hex hash of a closure's module names and source digests (independent of where files live)."""
    h = hashlib.sha256(b"import-closure-v1\n")
    for name in sorted(closure):
        h.update(f"{name}\0{closure[name].digest}\n".encode())
    return h.hexdigest()[:16]


def code_version_of(
    roots: Iterable[str],
    packages: Iterable[str],
    exclude: Iterable[str] = (),
    source_overrides: Mapping[str, str | bytes] | None = None,
    root_files: Mapping[str, Path] | None = None,
) -> str:
    """Code version of the import closure of ``roots`` (see ``import_closure``)."""
    return closure_version(import_closure(roots, packages, exclude, source_overrides, root_files))


def artifact_key(
    stage: str,
    schema_version: int,
    config: Any,
    upstream_keys: Mapping[str, str],
    code_ver: str,
) -> str:
    """sha256 of canonical JSON of {stage, schema version, config, sorted upstream keys, code version}."""
    payload = {
        "stage": stage,
        "schema_version": schema_version,
        "config": config,
        "upstream": dict(sorted(upstream_keys.items())),
        "code_version": code_ver,
    }
    return sha256_bytes(canonical_json(payload).encode())
