"""Toy stages for testing the spine (store, runner, Prefect caching) without domain code."""

from __future__ import annotations

import json
import sys
import textwrap
from pathlib import Path

import pytest

from padhoi import pipeline as pl
from padhoi.stage import StageContext, StageSpec


def _write_helper(dirpath: Path, body: str) -> None:
    (dirpath / "toy_helper.py").write_text(textwrap.dedent(body))


@pytest.fixture()
def toy_stages(tmp_path, monkeypatch):
    """Three toy stages a -> b, c (independent), with a helper module whose edits change a's code version.

    a reads the `schedule` section, c the `runner` section: changing one section recomputes
    exactly its stage and the descendants.
    """
    helper_dir = tmp_path / "toy_pkg"
    helper_dir.mkdir()
    _write_helper(helper_dir, "def factor():\n    return 2\n")
    monkeypatch.syspath_prepend(str(helper_dir))
    sys.modules.pop("toy_helper", None)
    calls: dict[str, int] = {"a": 0, "b": 0, "c": 0, "parts": 0}

    def run_a(ctx: StageContext) -> dict:
        calls["a"] += 1
        (ctx.out_dir / "a.json").write_text(json.dumps({"cron": ctx.config.dataset_cron}))
        return {"n": 1}

    def run_b(ctx: StageContext) -> dict:
        calls["b"] += 1
        a = json.loads((ctx.inputs["a"] / "a.json").read_text())
        (ctx.out_dir / "b.txt").write_text(a["cron"] * 2)
        return {"len": len(a["cron"])}

    def run_c(ctx: StageContext) -> dict:
        calls["c"] += 1
        (ctx.out_dir / "c.txt").write_text(str(ctx.config.max_workers))
        (ctx.out_dir / "report.md").write_text(
            f"# c\nmax_workers = {ctx.config.max_workers}\n"
        )  # a stage report
        return {}

    def parts_n(ctx: StageContext) -> int:
        return 3

    def run_part(ctx: StageContext, i: int) -> dict:
        calls["parts"] += 1
        (ctx.out_dir / f"part_{i}.txt").write_text(str(i * i))
        return {"i": i}

    def run_p(ctx: StageContext) -> dict:
        total = sum(int((ctx.out_dir / f"part_{f['i']}.txt").read_text()) for f in ctx.part_figures)
        (ctx.out_dir / "total.txt").write_text(str(total))
        return {"parts": len(ctx.part_figures), "total": total}

    stages = {
        "a": StageSpec("a", 1, "schedule", (), run_a, code_modules=("toy_helper",)),
        "b": StageSpec("b", 1, "store", ("a",), run_b, code_modules=("toy_helper",)),
        "c": StageSpec("c", 1, "runner", (), run_c, code_modules=("toy_helper",)),
        "p": StageSpec(
            "p",
            1,
            "runner",
            ("c",),
            run_p,
            num_parts=parts_n,
            run_part=run_part,
            code_modules=("toy_helper",),
        ),
    }
    monkeypatch.setattr(pl, "_builtin_stages", lambda: stages)
    return {"stages": stages, "calls": calls, "helper_dir": helper_dir}


@pytest.fixture()
def toy_profile(tmp_path):
    """A profile TOML whose store lives in tmp_path."""

    def make(**sections) -> str:
        lines = [
            'profile = "toy"',
            "[store]",
            f'root = "{tmp_path / "store"}"',
            "[runner]",
            'kind = "threads"',
            f"max_workers = {sections.get('max_workers', 2)}",
            "[schedule]",
            f'dataset_cron = "{sections.get("cron", "0 3 * * 0")}"',
        ]
        path = tmp_path / "toy.toml"
        path.write_text("\n".join(lines) + "\n")
        return str(path)

    return make
