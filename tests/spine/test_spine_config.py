"""Config loading: profiles, overrides, errors that name the field."""

from __future__ import annotations

import pytest

from padhoi.pipeline import ConfigError, load_config


def test_profiles_validate():
    for name in ("smoke", "default", "paper"):
        cfg = load_config(name)
        assert cfg.profile == name


def test_unknown_key_is_named(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('extends = "smoke"\n[runner]\nkindd = "threads"\n')
    with pytest.raises(ConfigError) as exc:
        load_config(str(bad))
    assert "runner.kindd" in str(exc.value) and "unknown key" in str(exc.value)


def test_bad_value_and_override():
    with pytest.raises(ConfigError, match="runner.max_workers"):
        load_config("smoke", ["runner.max_workers=0"])
    with pytest.raises(ConfigError, match="schedule.dataset_cron"):
        load_config("smoke", ["schedule.dataset_cron=every day"])
    cfg = load_config("smoke", ["runner.max_workers=3", "store.root=/tmp/x"])
    assert cfg.runner.max_workers == 3 and cfg.store.root == "/tmp/x"
    with pytest.raises(ConfigError, match="key.path=value"):
        load_config("smoke", ["runner.max_workers"])


def test_unknown_profile():
    with pytest.raises(ConfigError, match="unknown profile"):
        load_config("nope")


def test_not_hashed_fields_stay_out_of_keys():
    """A cache location cannot change outputs, so it must not change artifact keys."""
    a = load_config("smoke", ["body.cache_dir=/tmp/a"])
    b = load_config("smoke", ["body.cache_dir=/tmp/b"])
    assert a.body.cache_dir != b.body.cache_dir
    assert a.body.key_dump() == b.body.key_dump() and "cache_dir" not in a.body.key_dump()
    assert load_config("smoke", ["body.dtype=float64"]).body.key_dump() != a.body.key_dump()
    assert "boxes" in a.objects.key_dump() and a.objects.key_dump()["boxes"]["count"] == 12
