"""Two runs on one store at once: each key computed once, both succeed, the store verifies."""

from __future__ import annotations

import threading
import time

from faults_fixtures import publish

from padhoi.pipeline import Pipeline, load_config
from padhoi.stage import StageContext, StageSpec
from storage import ArtifactStore


def _toy_stages(calls: dict[str, int], lock: threading.Lock) -> dict[str, StageSpec]:
    """a (slow) -> p (3 parts, slow) ; every call counted."""

    def run_a(ctx: StageContext) -> dict:
        with lock:
            calls["a"] += 1
        time.sleep(0.4)  # long enough for the other run to arrive while a is being computed
        (ctx.out_dir / "a.txt").write_text("a")
        return {}

    def run_part(ctx: StageContext, i: int) -> dict:
        with lock:
            calls["parts"] += 1
        time.sleep(0.1)
        (ctx.out_dir / f"p{i}.txt").write_text(str(i))
        return {"i": i}

    def run_p(ctx: StageContext) -> dict:
        with lock:
            calls["p"] += 1
        return {"parts": len(ctx.part_figures)}

    return {
        "a": StageSpec("a", 1, "schedule", (), run_a, code_modules=()),
        "p": StageSpec(
            "p", 1, "runner", ("a",), run_p, code_modules=(), num_parts=lambda ctx: 3, run_part=run_part
        ),
    }


def test_two_concurrent_runs_compute_each_key_once_and_both_succeed(tmp_path):
    cfg = load_config("smoke", [f"store.root={tmp_path / 'store'}"])
    calls, lock = {"a": 0, "p": 0, "parts": 0}, threading.Lock()
    stages = _toy_stages(calls, lock)
    results: list[dict] = [{}, {}]
    errors: list[BaseException] = []

    def run(i: int) -> None:
        try:
            results[i] = Pipeline(cfg, stages=stages).run(["p"])
        except BaseException as exc:  # surfaced below
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not errors, errors
    assert calls == {"a": 1, "p": 1, "parts": 3}  # the second run waited on each key, then reused it
    assert sorted(r["a"].status for r in results) == ["computed", "reused"]
    assert results[0]["p"].ref == results[1]["p"].ref
    store = ArtifactStore(tmp_path / "store")
    assert not any(store.verify_all().values())  # every artifact verifies
    assert not list((tmp_path / "store" / ".staging").glob("*-*"))  # no staging folder left behind


def test_publish_never_replaces_a_valid_artifact_a_reader_may_hold(store):
    ref = publish(store, "s", "k1", b"first")
    path = store.open_local(ref) / "data.bin"
    again = publish(store, "s", "k1", b"second")  # a concurrent or forced writer of the same key
    assert again == ref and path.read_bytes() == b"first" and store.verify("s", "k1") == []
    (path.parent / "manifest.json").unlink()  # corrupt: now it is replaced
    publish(store, "s", "k1", b"third")
    assert path.read_bytes() == b"third"


def test_runs_that_create_one_fresh_store_at_once_all_see_a_store(tmp_path):
    """Measured: three threads creating a fresh store raced on its marker ('not an artifact store') in ~1 of 10."""
    for trial in range(40):
        root = tmp_path / f"s{trial}"
        errors: list[BaseException] = []

        def make(root=root, errors=errors) -> None:
            try:
                ArtifactStore(root).staging_dir()
            except BaseException as exc:  # surfaced below
                errors.append(exc)

        threads = [threading.Thread(target=make) for _ in range(3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(30)
        assert not errors, errors
