"""padhoi.dataset.splits: object-level leakage, deterministic mixing, substitution ratios."""

from __future__ import annotations

import numpy as np
import pytest

from padhoi.dataset.configuration_dataset import MixConfig, SplitConfig
from padhoi.dataset.splits import SplitLeakError, SplitResult, check_no_leak, make_splits

OBJECTS = {f"o{i}": ("unseen" if i in (3, 7) else "seen") for i in range(10)}


def _episodes(n_real: int = 60, n_sim: int = 120, seed: int = 0):
    rng = np.random.default_rng(seed)
    objs = [f"o{int(i)}" for i in rng.integers(0, 10, n_real + n_sim)]
    return objs, ["real"] * n_real + ["sim"] * n_sim


def test_unseen_objects_never_in_train_or_val() -> None:
    objs, srcs = _episodes()
    cfg = SplitConfig(seed=3, unseen_objects=("o5",), val_fraction=0.2)
    res = make_splits(objs, srcs, OBJECTS, cfg)
    unseen = {"o3", "o7", "o5"}
    for name in ("train", "val"):
        assert not {objs[i] for i in res.splits[name]} & unseen
    assert {objs[i] for i in res.splits["test_unseen"]} == unseen & set(objs)
    assert sorted(i for v in res.splits.values() for i in v) == list(range(len(objs)))


def test_leak_check_fails_on_a_leak() -> None:
    bad = SplitResult({"train": [0, 1], "val": [], "test_unseen": [2], "unused": []})
    with pytest.raises(SplitLeakError, match="o3"):
        check_no_leak(bad, ["o1", "o3", "o3"], {"o3"})
    dup = SplitResult({"train": [0, 1], "val": [1], "test_unseen": [], "unused": []})
    with pytest.raises(SplitLeakError, match="appear in"):
        check_no_leak(dup, ["o1", "o2"], set())


def test_deterministic_given_seed() -> None:
    objs, srcs = _episodes()
    cfg = SplitConfig(seed=11, mix=MixConfig(mode="substitute", sim_fraction=0.5))
    a, b = make_splits(objs, srcs, OBJECTS, cfg), make_splits(objs, srcs, OBJECTS, cfg)
    assert a.splits == b.splits
    c = make_splits(objs, srcs, OBJECTS, SplitConfig(seed=12, mix=cfg.mix))
    assert c.splits["train"] != a.splits["train"]


@pytest.mark.parametrize("frac", [0.0, 0.3, 0.5, 0.8])
def test_fixed_budget_substitution(frac: float) -> None:
    objs, srcs = _episodes()
    cfg = SplitConfig(seed=0, mix=MixConfig(mode="substitute", sim_fraction=frac, budget=40))
    res = make_splits(objs, srcs, OBJECTS, cfg)
    train = res.splits["train"]
    n_sim = sum(srcs[i] == "sim" for i in train)
    assert len(train) == 40 and n_sim == round(frac * 40)
    assert res.figures["mix_shortfall"] == 0


def test_union_and_shortage() -> None:
    objs, srcs = _episodes(n_real=30, n_sim=5)
    union = make_splits(objs, srcs, OBJECTS, SplitConfig(val_fraction=0.0))
    seen = [i for i, o in enumerate(objs) if OBJECTS[o] == "seen"]
    assert union.splits["train"] == seen
    cfg = SplitConfig(mix=MixConfig(mode="substitute", sim_fraction=0.8, budget=20))
    capped = make_splits(objs, srcs, OBJECTS, cfg)
    assert capped.figures["mix_shortfall"] > 0 and capped.figures["train_sim"] < 16
    with pytest.raises(ValueError, match="short by"):
        make_splits(objs, srcs, OBJECTS, SplitConfig(mix=cfg.mix.model_copy(update={"on_shortage": "error"})))


def test_a_sources_own_train_test_split_is_kept() -> None:
    """OMOMO's test file (declared 'test') is the seen evaluation set; its train file (declared 'train') never is."""
    objs, srcs = _episodes()
    declared = ["test" if i < 20 else "train" if i < 60 else "auto" for i in range(len(objs))]
    cfg = SplitConfig(seed=3, val_fraction=0.2)
    res = make_splits(objs, srcs, OBJECTS, cfg, declared)
    unseen = {"o3", "o7"}
    val = set(res.splits["val"])
    declared_test_seen = {i for i in range(20) if objs[i] not in unseen}
    assert declared_test_seen <= val  # every declared test episode of a seen object is evaluated
    assert not any(declared[i] == "train" for i in val)  # no declared train episode ever is
    assert {
        i for i in val if srcs[i] == "real"
    } == declared_test_seen  # no random real draws beside the test file
    assert any(srcs[i] == "sim" for i in val)  # sim still draws its val fraction
    assert all(i in res.splits["test_unseen"] for i in range(20) if objs[i] in unseen)
    assert not set(res.splits["train"]) & declared_test_seen
    assert res.figures["val_declared"] == len(declared_test_seen)
    with pytest.raises(ValueError, match="declared"):
        make_splits(objs, srcs, OBJECTS, cfg, ["held"] * len(objs))
