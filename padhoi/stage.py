"""The stage contract: every box of the pipeline is a pure function of (config section, upstream artifacts).

A stage never imports Prefect and never touches the artifact store directly. The runner
(`padhoi.pipeline`) resolves the artifact key, hands the stage local folders of its upstream
artifacts (read-only) and an empty output folder, and publishes what the stage wrote.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from storage.hashing import ModuleSource, closure_version, import_closure, package_modules


def _no_progress(fraction: float, message: str = "") -> None:
    """Default progress sink (fraction in [0, 1])."""


@dataclass
class StageContext:
    """What a stage function receives."""

    config: BaseModel  # this stage's resolved config section
    inputs: dict[str, Path]  # upstream stage name -> local artifact folder (read-only)
    out_dir: Path  # empty folder; everything written here becomes the artifact
    upstream_keys: dict[str, str] = field(default_factory=dict)  # upstream stage name -> artifact key
    shared: dict[str, BaseModel] = field(default_factory=dict)  # declared shared sections, e.g. "body", "sim"
    part_figures: list[dict[str, Any]] = field(
        default_factory=list
    )  # partitioned stages: what each part returned
    progress: Callable[[float, str], None] = _no_progress


StageFn = Callable[[StageContext], dict[str, Any]]
PartCountFn = Callable[[StageContext], int]
PartFn = Callable[[StageContext, int], dict[str, Any]]
ExternalInputsFn = Callable[[BaseModel], list[Path]]


@dataclass(frozen=True)
class StageSpec:
    """Static description of a stage.

    The stage's *code version* (part of its key) is the import closure of the modules that define
    ``run`` (and ``run_part``/``num_parts``/``external_inputs``): every ``padhoi``/``storage`` module
    they import, at top level or inside functions, with parent packages and ``__init__`` re-exports,
    minus ``FRONT_END_MODULES`` (see ``stage_code_closure``). Editing any helper the stage really
    reaches recomputes it; editing a CLI does not. ``code_modules`` is an optional *extra*: dotted
    modules or packages (a package = every module below it) the imports cannot show, e.g. code loaded
    from a computed name; their own imports are followed too. Files outside Python go through
    ``external_inputs`` instead. A stage may be *partitioned* (see ``num_parts``/``run_part``) so the
    flow can fan it out. ``shared_sections`` names root-config sections other than its own that the
    stage reads (e.g. the ``body`` model choice or the ``sim`` physics settings); they are part of the
    key and arrive in ``StageContext.shared``. ``run`` returns JSON-serialisable figures (counts,
    quality) that go into the manifest.
    """

    name: str
    schema_version: int
    config_section: str
    upstream: tuple[str, ...]
    run: StageFn
    description: str = ""
    code_modules: tuple[str, ...] = ()  # extra code the import closure cannot see (dynamic imports)
    shared_sections: tuple[str, ...] = ()  # other root-config sections this stage reads (hashed into its key)
    # Partitioned stages (fan-out): ``num_parts(ctx)`` independent parts, each written by exactly one
    # ``run_part(ctx, i)`` call into its own files under ``ctx.out_dir`` (one writer per shard); the
    # flow runs parts on its task runner (processes, Dask, Ray), then ``run(ctx)`` finalises with
    # ``ctx.part_figures`` filled in part order.
    num_parts: PartCountFn | None = None
    run_part: PartFn | None = None
    # Files the stage reads from outside the store (user meshes, mocap files, installed package data):
    # their content fingerprints join the key, so replacing a file recomputes the stage.
    external_inputs: ExternalInputsFn | None = None


# --------------------------------------------------------------------------- code versions
# Top-level packages whose modules make up a stage's code (``flows`` is orchestration: no results).
CODE_PACKAGES: tuple[str, ...] = ("padhoi", "storage")
# Front-end modules that cannot change a stage's results, left out of every code version and not
# followed (fnmatch patterns on dotted names): command-line wiring (any ``cli`` module) and the
# visual checks of ``padhoi.viz``. Caveat: rollouts/retarget_eval write preview videos through
# ``padhoi.viz``; no stage reads them, and a renderer edit does not re-render cached previews.
FRONT_END_MODULES: tuple[str, ...] = ("*.cli", "*.cli.*", "padhoi.viz", "padhoi.viz.*")


def _defining_files(spec: StageSpec) -> dict[str, Path | None]:
    """Module name -> source file (None if unknown) of each function the stage declares."""
    out: dict[str, Path | None] = {}
    for fn in (spec.run, spec.run_part, spec.num_parts, spec.external_inputs):
        if fn is None:
            continue
        fn = inspect.unwrap(getattr(fn, "func", fn))  # functools.partial, decorators
        module = getattr(fn, "__module__", None)
        try:
            file = inspect.getsourcefile(fn)
        except TypeError:  # a builtin or a callable instance
            file = None
        if module:
            out.setdefault(module, Path(file) if file else None)
    return out


def stage_root_modules(spec: StageSpec) -> tuple[str, ...]:
    """Modules the closure starts from: those defining the stage's functions, plus ``code_modules``."""
    extra = {m for name in spec.code_modules for m in package_modules(name)}
    return tuple(sorted(set(_defining_files(spec)) | extra))


def stage_code_closure(
    spec: StageSpec, source_overrides: Mapping[str, str | bytes] | None = None
) -> dict[str, ModuleSource]:
    """The modules whose source forms ``spec``'s code version (``source_overrides``: module -> source
    standing in for its file, to see what an edit would do)."""
    files = {m: f for m, f in _defining_files(spec).items() if f is not None}
    return import_closure(stage_root_modules(spec), CODE_PACKAGES, FRONT_END_MODULES, source_overrides, files)


def stage_code_version(spec: StageSpec, source_overrides: Mapping[str, str | bytes] | None = None) -> str:
    """16-hex hash of the stage's import closure (module names + source digests)."""
    return closure_version(stage_code_closure(spec, source_overrides))
