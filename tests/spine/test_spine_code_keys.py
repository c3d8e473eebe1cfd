"""Cache keys follow the real imports: a stage's code version is the import closure of the module
that defines it (front ends excluded), and location fields stay out of keys."""

from __future__ import annotations

import functools
import shutil
import textwrap
import time
from pathlib import Path

import pytest
from pydantic import BaseModel, Field

from padhoi import pipeline as pl
from padhoi.configuration_base import LOCATION, StrictConfig, is_unkeyed, key_dump, location_field
from padhoi.pipeline import PadhoiConfig, Pipeline, load_config
from padhoi.stage import StageSpec, stage_code_closure, stage_code_version
from storage.hashing import code_version_of, import_closure

PADHOI = Path(pl.__file__).resolve().parent
CONSTANTS_EDIT = ("(0.0, 0.0, 0.236151),", "(0.0, 0.0, 0.246151),")  # torso offset of the physics humanoid


def _edited(module: str, old: str | None = None, new: str = "") -> dict[str, str]:
    """``source_overrides`` for an edit of ``module`` (a replacement, else an appended line)."""
    path = PADHOI.parent.joinpath(*module.split(".")).with_suffix(".py")
    src = path.read_text()
    if old is None:
        return {module: src + "\nEDITED = True  # an edit\n"}
    assert src.count(old) == 1, f"{old!r} must occur once in {path}"
    return {module: src.replace(old, new)}


def _plan_keys(cfg: PadhoiConfig, source_overrides: dict[str, str] | None = None) -> dict[str, str]:
    """Artifact key of every stage (fixed fake upstream keys), as if ``source_overrides`` were on disk."""
    pipe = Pipeline(cfg)
    fake = {name: pipe.store.ref(name, f"{i:064x}") for i, name in enumerate(pipe.stages)}
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(
            pl, "stage_code_version", functools.partial(stage_code_version, source_overrides=source_overrides)
        )
        return {name: pipe.plan(name, fake).key for name in pipe.stages}


@pytest.fixture(scope="module")
def smoke(tmp_path_factory) -> PadhoiConfig:
    return load_config("smoke", [f"store.root={tmp_path_factory.mktemp('store')}"])


@pytest.fixture(scope="module")
def base_keys(smoke) -> dict[str, str]:
    return _plan_keys(smoke)


# --------------------------------------------------------------------------- (a) real imports count
def test_editing_body_constants_changes_experts_and_rollouts(smoke, base_keys):
    """The MJCF is built from padhoi/body/constants.py: editing a humanoid offset recomputes the experts
    and rollouts (the old hand lists, ``padhoi.rl`` + ``padhoi.sim``, missed it)."""
    keys = _plan_keys(smoke, _edited("padhoi.body.constants", *CONSTANTS_EDIT))
    changed = {s for s in keys if keys[s] != base_keys[s]}
    assert {"experts", "rollouts"} <= changed
    assert "objects" not in changed  # objects does not import the body constants
    assert _plan_keys(smoke) == base_keys  # nothing on disk changed


def test_editing_rotations_changes_experts(smoke, base_keys):
    keys = _plan_keys(smoke, _edited("padhoi.geometry.rotations"))
    assert keys["experts"] != base_keys["experts"] and keys["rollouts"] != base_keys["rollouts"]


# --------------------------------------------------------------------------- (b) front ends do not count
@pytest.mark.parametrize(
    "module", ["padhoi.diffusion.cli", "padhoi.rl.cli", "padhoi.viz.video", "padhoi.viz.mujoco_render"]
)
def test_editing_a_front_end_changes_no_key(smoke, base_keys, module):
    assert _plan_keys(smoke, _edited(module)) == base_keys


def test_editing_diffusion_code_changes_diffusion_keys_only_where_imported(smoke, base_keys):
    keys = _plan_keys(smoke, _edited("padhoi.diffusion.modeling_diffusion"))
    changed = {s for s in keys if keys[s] != base_keys[s]}
    assert changed == {"diffusion", "evaluate"}


# --------------------------------------------------------------------------- (c) locations do not count
def test_location_fields_change_no_key_recipe_fields_do(tmp_path):
    root = [f"store.root={tmp_path / 'store'}"]
    base = _plan_keys(load_config("smoke", root))
    moved = _plan_keys(
        load_config(
            "smoke",
            [
                *root,
                f"diffusion.train.checkpoint_dir={tmp_path / 'ck'}",
                f"experts.checkpoint_dir={tmp_path / 'training'}",
                f"retargeter.checkpoint_dir={tmp_path / 'rt'}",
                f"body.cache_dir={tmp_path / 'anny'}",
            ],
        )
    )
    assert moved == base
    lr = _plan_keys(
        load_config("smoke", [*root, "diffusion.train.lr=0.000123"])
    )  # a recipe field, same section
    assert {s for s in lr if lr[s] != base[s]} == {"diffusion"}  # (downstream follows by its upstream key)


def test_shipped_experts_keyed_by_content_not_folder(tmp_path):
    """``experts.shipped_dir`` is a location: the same weights elsewhere give the same key (their
    contents join it through ``external_inputs``), edited weights a new one."""
    from padhoi.rl.stage import ASSET_DIR

    root = [f"store.root={tmp_path / 'store'}"]
    ship = tmp_path / "ship"
    shutil.copytree(ASSET_DIR, ship)
    base = _plan_keys(load_config("smoke", root))["experts"]
    cfg = load_config("smoke", [*root, f"experts.shipped_dir={ship}"])
    assert _plan_keys(cfg)["experts"] == base
    (ship / "sit" / "manifest.json").write_text((ship / "sit" / "manifest.json").read_text() + "\n")
    assert _plan_keys(cfg)["experts"] != base


def _marked(model: type[BaseModel], prefix: str = "") -> set[str]:
    out: set[str] = set()
    for name, info in model.model_fields.items():
        if is_unkeyed(info):
            out.add(prefix + name)
        ann = info.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            out |= _marked(ann, f"{prefix}{name}.")
    return out


def test_marked_location_fields():
    """The fields left out of keys, pinned (a new one should be a deliberate choice)."""
    assert _marked(PadhoiConfig) == {
        "store.root",
        "body.cache_dir",
        "diffusion.train.checkpoint_dir",
        "retargeter.checkpoint_dir",
        "retargeter.shipped_dir",
        "experts.checkpoint_dir",
        "experts.shipped_dir",
    }


def test_key_dump_honours_markers_at_every_level():
    class Inner(BaseModel):  # a plain pydantic model (a plugin's), not a StrictConfig
        where: str = location_field("a")
        steps: int = 3

    class Outer(StrictConfig):
        inner: Inner = Field(default_factory=Inner)
        many: tuple[Inner, ...] = (Inner(),)
        out_dir: str = Field("x", json_schema_extra=LOCATION)

    dumped = Outer(inner=Inner(where="b")).key_dump()
    assert dumped == {"inner": {"steps": 3}, "many": [{"steps": 3}]}
    assert key_dump(Inner(where="z")) == {"steps": 3}


# --------------------------------------------------------------------------- (d) what the closure holds
def test_experts_closure_follows_imports():
    specs = pl.default_stages()
    closure = stage_code_closure(specs["experts"])
    assert {
        "padhoi.body.constants",
        "padhoi.geometry.rotations",
        "padhoi.sim.mjcf",
        "padhoi.rl.stage",
    } <= set(closure)
    # re-exported by padhoi/sim/tasks/__init__.py only
    assert {
        "padhoi.sim.tasks",
        "padhoi.sim.tasks.carry",
        "padhoi.sim.tasks.sit",
        "padhoi.sim.tasks.climb",
    } <= set(closure)
    assert "padhoi.objects.library" in closure  # a lazy export of padhoi/objects/__init__.py
    assert "padhoi.rl.cli" not in closure and not any(m.startswith("padhoi.viz") for m in closure)
    assert not any(
        m.endswith(".cli") or m.startswith("flows")
        for c in map(stage_code_closure, specs.values())
        for m in c
    )
    assert stage_code_closure(specs["rollouts"]) == closure  # same defining module


def test_closure_of_all_stages_is_fast_when_cached():
    specs = pl.default_stages()
    for spec in specs.values():
        stage_code_closure(spec)
    t = time.perf_counter()
    sizes = {name: len(stage_code_closure(spec)) for name, spec in specs.items()}
    assert time.perf_counter() - t < 2.0, "cached closures of every stage should take well under a second"
    assert all(n > 5 for n in sizes.values())


# --------------------------------------------------------------------------- the generic walker
@pytest.fixture()
def toy_tree(tmp_path, monkeypatch):
    """A throwaway top-level package exercising every import form the walker must see."""
    pkg = tmp_path / "ckpkg"
    files = {
        "__init__.py": "",
        "front/__init__.py": "",
        "front/cli.py": "from ckpkg import core\n",
        "sub/__init__.py": "from .leaf import leaf_fn\n",  # re-export
        "sub/leaf.py": "def leaf_fn():\n    return 1\n",
        "core.py": textwrap.dedent("""
            from __future__ import annotations
            from typing import TYPE_CHECKING
            import json
            from . import sub
            from .front import cli
            if TYPE_CHECKING:
                from ckpkg import typing_only
            LAZY = {"thing": "ckpkg.lazy_target"}
            def run():
                from .helpers.deep import value  # lazy, inside a function
                return value
            """),
        "helpers/__init__.py": "",
        "helpers/deep.py": "from ..sub import leaf\nvalue = 2\n",
        "lazy_target.py": "",
        "typing_only.py": "",
        "unused.py": "",
    }
    for rel, text in files.items():
        (pkg / rel).parent.mkdir(parents=True, exist_ok=True)
        (pkg / rel).write_text(text)
    monkeypatch.syspath_prepend(str(tmp_path))
    return pkg


def test_walker_sees_every_import_form(toy_tree):
    closure = import_closure(["ckpkg.core"], ["ckpkg"], exclude=["*.cli"])
    assert set(closure) == {
        "ckpkg",
        "ckpkg.core",
        "ckpkg.sub",
        "ckpkg.sub.leaf",
        "ckpkg.front",
        "ckpkg.helpers",
        "ckpkg.helpers.deep",
        "ckpkg.lazy_target",
    }
    assert closure["ckpkg.sub"].is_package and closure["ckpkg.sub.leaf"].path == toy_tree / "sub" / "leaf.py"


def test_walker_overrides_and_edits(toy_tree):
    args = (["ckpkg.core"], ["ckpkg"], ["*.cli"])
    v0 = code_version_of(*args)
    assert code_version_of(*args, source_overrides={"ckpkg.front.cli": "# edited\n"}) == v0  # excluded
    assert code_version_of(*args, source_overrides={"ckpkg.unused": "x = 1\n"}) == v0  # not imported
    assert code_version_of(*args, source_overrides={"ckpkg.sub.leaf": "def leaf_fn():\n    return 2\n"}) != v0
    # an override that adds an import pulls the new module in
    core = (toy_tree / "core.py").read_text() + "import ckpkg.unused\n"
    assert "ckpkg.unused" in import_closure(*args, source_overrides={"ckpkg.core": core})
    # a real edit on disk is seen by the next call (sources are re-read; only parsing is cached)
    (toy_tree / "helpers" / "deep.py").write_text("from ..sub import leaf\nvalue = 3\n")
    assert code_version_of(*args) != v0


def test_toy_stage_closure_starts_at_its_defining_file(toy_stages):
    """A stage defined outside the project packages (here the spine conftest) is rooted at that file;
    ``code_modules`` extras join the closure."""
    spec: StageSpec = toy_stages["stages"]["a"]
    closure = stage_code_closure(spec)
    assert "toy_helper" in closure
    assert any(m.path == Path(__file__).with_name("conftest.py") for m in closure.values())
    assert "padhoi.pipeline" in closure  # the conftest imports it
