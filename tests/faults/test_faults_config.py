"""Bad configuration is one clear line naming the field or file: profile loops, impossible cron."""

from __future__ import annotations

import pytest

from padhoi.configuration_pipeline import ScheduleConfig
from padhoi.pipeline import ConfigError, load_config


def test_a_profile_that_extends_itself_names_the_loop(tmp_path):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text(f'extends = "{b}"\n')
    b.write_text(f'extends = "{a}"\n')
    with pytest.raises(ConfigError, match=r"loops back to itself \(a -> b -> a\)"):
        load_config(str(a))
    a.write_text(f'extends = "{a}"\n')
    with pytest.raises(ConfigError, match=r"\(a -> a\)"):
        load_config(str(a))


def test_an_impossible_cron_is_refused_at_config_time():
    with pytest.raises(ValueError, match=r"dataset_cron='99 99 \* \* \*' is not a valid cron"):
        ScheduleConfig(dataset_cron="99 99 * * *")
    assert ScheduleConfig(dataset_cron="*/15 3 * * 1-5").dataset_cron == "*/15 3 * * 1-5"
    with pytest.raises(ConfigError, match="schedule.dataset_cron"):
        load_config("smoke", ["schedule.dataset_cron=99 99 * * *"])
