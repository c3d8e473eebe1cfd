"""Object-level seen/unseen splits and real/sim mixing (deterministic given a seed).

Splits (episode indices into the store):

- ``test_unseen``: every episode whose object is unseen (library split ``unseen`` or listed in
  ``SplitConfig.unseen_objects``) — real and sim alike. No unseen object ever reaches train/val.
- ``val``: every seen-object episode its source declares ``test`` (``MotionSourceConfig.split``: OMOMO's test file, a
  held-out clip), plus ``val_fraction`` of the other seen-object episodes (per source, at least one when the source
  has two or more), chosen by a seeded permutation among those not declared ``train``.
- ``train``: the remaining seen-object episodes after mixing (``MixConfig``).
- ``unused``: seen-object, non-val episodes that the fixed-budget mix left out.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from padhoi.dataset.configuration_dataset import SplitConfig

SPLIT_NAMES = ("train", "val", "test_unseen", "unused")


class SplitLeakError(RuntimeError):
    """An unseen object ended up in train or val."""


@dataclass
class SplitResult:
    """Episode indices per split plus the figures of the mix."""

    splits: dict[str, list[int]]
    figures: dict[str, float | int | str] = field(default_factory=dict)

    def split_of(self, n_episodes: int) -> list[str]:
        """Split name of each episode ``0..n_episodes-1``."""
        out = ["unused"] * n_episodes
        for name, idx in self.splits.items():
            for i in idx:
                out[i] = name
        return out


def _rng(seed: int, *salt: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, *salt]))


def make_splits(
    object_ids: Sequence[str],
    sources: Sequence[str],
    object_splits: Mapping[str, str],
    config: SplitConfig,
    declared: Sequence[str] | None = None,
) -> SplitResult:
    """Assign every episode (``object_ids[i]``, ``sources[i]`` in {"real", "sim"}) to a split.

    ``object_splits`` maps object id → "seen" | "unseen" (the objects library). Objects missing
    from it are treated as seen unless listed in ``config.unseen_objects``. ``declared[i]``: the split the
    episode's source declares ("train" | "test" | "auto"; None = all "auto").
    """
    if len(object_ids) != len(sources):
        raise ValueError(f"make_splits: {len(object_ids)} object ids but {len(sources)} sources")
    bad = sorted({s for s in sources if s not in ("real", "sim")})
    if bad:
        raise ValueError(f"make_splits: sources {bad} are not 'real' or 'sim'")
    declared = list(declared) if declared is not None else ["auto"] * len(object_ids)
    if len(declared) != len(object_ids) or set(declared) - {"auto", "train", "test"}:
        raise ValueError("make_splits: declared must give 'auto', 'train' or 'test' for every episode")
    unseen = {o for o, s in object_splits.items() if s == "unseen"} | set(config.unseen_objects)
    n = len(object_ids)
    test = [i for i in range(n) if object_ids[i] in unseen]
    fixed_val = [i for i in range(n) if object_ids[i] not in unseen and declared[i] == "test"]
    seen = {
        src: [
            i for i in range(n) if object_ids[i] not in unseen and sources[i] == src and declared[i] != "test"
        ]
        for src in ("real", "sim")
    }

    val: list[int] = list(fixed_val)
    pool: dict[str, list[int]] = {}
    for k, src in enumerate(("real", "sim")):
        idx = np.asarray(seen[src], dtype=np.int64)
        perm = idx[_rng(config.seed, 1, k).permutation(len(idx))] if len(idx) else idx
        drawable = [int(i) for i in perm if declared[i] == "auto"]
        if any(sources[i] == src for i in fixed_val):  # the source declares its test set: draw none from it
            drawable = []
        n_val = int(round(config.val_fraction * len(idx)))
        if config.val_fraction > 0 and len(idx) >= 2:
            n_val = max(n_val, 1)
        n_val = min(n_val, max(len(idx) - 1, 0), len(drawable))
        drawn = set(drawable[:n_val])
        val += sorted(drawn)
        pool[src] = [int(i) for i in perm if int(i) not in drawn]

    mix = config.mix
    figures: dict[str, float | int | str] = {"mix_mode": mix.mode}
    if mix.mode == "union":
        train = pool["real"] + pool["sim"]
        unused: list[int] = []
    else:
        budget = mix.budget if mix.budget is not None else len(pool["real"])
        want_sim = int(round(mix.sim_fraction * budget))
        want_real = budget - want_sim
        short = {s: w - len(pool[s]) for s, w in (("sim", want_sim), ("real", want_real)) if w > len(pool[s])}
        if short and mix.on_shortage == "error":
            raise ValueError(
                f"shards.split.mix: budget {budget} at sim_fraction {mix.sim_fraction} needs {want_sim} sim and "
                f"{want_real} real training episodes; short by {short}. Lower the budget or set on_shortage='cap'"
            )
        take_sim, take_real = min(want_sim, len(pool["sim"])), min(want_real, len(pool["real"]))
        train = pool["real"][:take_real] + pool["sim"][:take_sim]
        unused = pool["real"][take_real:] + pool["sim"][take_sim:]
        figures.update(
            mix_budget=budget,
            mix_requested_sim=want_sim,
            mix_requested_real=want_real,
            mix_shortfall=int(sum(short.values())),
        )
    n_sim_train = sum(1 for i in train if sources[i] == "sim")
    figures.update(
        train_episodes=len(train),
        train_sim=n_sim_train,
        train_real=len(train) - n_sim_train,
        train_sim_fraction=(n_sim_train / len(train)) if train else 0.0,
        val_episodes=len(val),
        val_declared=len(fixed_val),
        test_unseen_episodes=len(test),
        unused_episodes=len(unused),
        unseen_objects=len({object_ids[i] for i in test}),
    )
    result = SplitResult(
        {"train": sorted(train), "val": sorted(val), "test_unseen": sorted(test), "unused": sorted(unused)},
        figures,
    )
    check_no_leak(result, object_ids, unseen)
    return result


def check_no_leak(result: SplitResult, object_ids: Sequence[str], unseen: set[str]) -> None:
    """Raise ``SplitLeakError`` if an unseen object is in train/val or an episode sits in two splits."""
    for name in ("train", "val"):
        leaked = sorted({object_ids[i] for i in result.splits.get(name, []) if object_ids[i] in unseen})
        if leaked:
            raise SplitLeakError(f"split {name!r} contains unseen objects {leaked}")
    seen_idx: set[int] = set()
    for name, idx in result.splits.items():
        dup = seen_idx & set(idx)
        if dup:
            raise SplitLeakError(f"episodes {sorted(dup)[:5]} appear in split {name!r} and another split")
        seen_idx |= set(idx)
