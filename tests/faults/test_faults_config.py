"""Bad configuration is one clear line naming the field or file: profile loops, impossible cron."""

from __future__ import annotations

import pytest

from padhoi.configuration_pipeline import ScheduleConfig, cron_problem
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


# (expression, valid for padhoi); padhoi's check is a strict subset of Prefect's parser (L, #, ? and reversed
# ranges are Prefect-only), so every cron padhoi accepts is one Prefect schedules
CRONS = [
    ("0 3 * * 0", True),
    ("*/15 3 * * 1-5", True),
    ("0,30 */2 * * *", True),
    ("1-5/2 * * * *", True),
    ("5/10 * * * *", True),
    ("0 0 * JAN-MAR mon-fri", True),
    ("0 0 * * 7", True),
    ("0 0 31 2 *", True),
    ("99 99 * * *", False),
    ("0 0 0 1 *", False),
    ("0 0 * 13 *", False),
    ("0 0 * * 8", False),
    ("0 24 * * *", False),
    ("-1 * * * *", False),
    ("*/0 * * * *", False),
    ("* * *", False),
    ("a b c d e", False),
    ("H * * * *", False),
    ("0 0 L * *", False),
    ("0 0 * * 1#2", False),
]


@pytest.mark.parametrize(("cron", "valid"), CRONS)
def test_cron_check_agrees_with_prefects_parser(cron, valid):
    from prefect.client.schemas.schedules import CronSchedule

    assert (cron_problem(cron) is None) == valid, cron_problem(cron)
    if valid:
        CronSchedule(cron=cron)  # what padhoi accepts, the scheduler accepts
    elif cron.split()[0] in ("99", "-1", "a", "H") or " 24 " in cron or "13" in cron or cron.endswith(" 8"):
        with pytest.raises(ValueError):  # and what both refuse, Prefect refuses too
            CronSchedule(cron=cron)
