"""The layering the architecture promises, checked on the real import graph: the domain library (``padhoi``) never
imports Prefect, and ``storage`` imports neither Prefect nor ``padhoi`` (it knows nothing of HOI)."""

from __future__ import annotations

import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _modules(package: str) -> list[str]:
    mods = [package]
    for info in pkgutil.walk_packages([str(ROOT / package)], prefix=f"{package}."):
        mods.append(info.name)
    return sorted(mods)


def _imported_after(modules: list[str]) -> set[str]:
    """Top-level packages present in ``sys.modules`` after importing ``modules`` in a fresh interpreter."""
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}:\n"
        "    importlib.import_module(m)\n"
        "print(' '.join(sorted({k.split('.')[0] for k in sys.modules})))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300, check=True
    )
    return set(out.stdout.split())


@pytest.mark.parametrize(
    ("package", "forbidden"), [("padhoi", {"prefect"}), ("storage", {"prefect", "padhoi"})]
)
def test_layer_never_imports_the_layers_above(package, forbidden):
    modules = [m for m in _modules(package) if not m.endswith("__main__")]
    assert len(modules) > 3
    assert not (_imported_after(modules) & forbidden)


def _imports_in_source(package: str) -> dict[str, set[str]]:
    """Top-level names every ``import`` statement of the package's files names, lazy ones inside functions too."""
    import ast

    out: dict[str, set[str]] = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        names: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
        out[str(path.relative_to(ROOT))] = names
    return out


@pytest.mark.parametrize(
    ("package", "forbidden"), [("padhoi", {"prefect"}), ("storage", {"prefect", "padhoi"})]
)
def test_no_import_statement_reaches_up_even_inside_a_function(package, forbidden):
    files = _imports_in_source(package)
    assert len(files) > 3
    assert {f: names & forbidden for f, names in files.items() if names & forbidden} == {}
