"""Clip references and record names (padhoi.motion.clip_ref): parse, round trip, errors, and the sites that use them."""

from __future__ import annotations

from pathlib import Path

import pytest

from padhoi.motion.clip_ref import (
    ACCEPTED_FORMS,
    CLIP_KINDS,
    ClipRef,
    clip_of_kind,
    clip_stem,
    split_record_name,
)

CONFIG_FORMS = [
    "walk",
    "omomo_demo:sub3_largebox_003",
    "authored:sit_down",
    "authored:stand_up",
    "climb_demo:all",
    "climb_demo:mocap_climb_seq_0",
]


@pytest.mark.parametrize("text", CONFIG_FORMS)
def test_parse_round_trips(text):
    ref = ClipRef.parse(text)
    assert str(ref) == text
    assert ClipRef.parse(str(ref)) == ref


def test_parse_kinds_and_clips():
    assert ClipRef.parse("walk") == ClipRef("deepmimic", "walk")
    assert ClipRef.parse("deepmimic:walk") == ClipRef("deepmimic", "walk")  # explicit kind, same clip
    assert (
        str(ClipRef.parse("deepmimic:walk")) == "walk"
    )  # the config form of a DeepMimic clip is its bare name
    assert ClipRef.parse("omomo_demo:sub3_largebox_003") == ClipRef("omomo_demo", "sub3_largebox_003")
    assert ClipRef.parse("authored:sit_down").kind == "authored"
    assert ClipRef.parse("climb_demo:all").is_all and not ClipRef.parse("climb_demo:mocap_climb_seq_0").is_all
    assert ClipRef.parse("mocap_climb_seq_0", default_kind="climb_demo") == ClipRef(
        "climb_demo", "mocap_climb_seq_0"
    )
    assert set(CLIP_KINDS) == {"deepmimic", "omomo_demo", "authored", "climb_demo"}
    # frozen and hashable: usable as set members / dict keys
    assert len({ClipRef.parse("walk"), ClipRef("deepmimic", "walk")}) == 1
    with pytest.raises(AttributeError):
        ClipRef.parse("walk").clip = "run"  # type: ignore[misc]


@pytest.mark.parametrize(
    "text",
    [
        "foo:bar",
        "amass:CMU/01_01",
        "omomo_demo:",
        ":walk",
        "",
        "omomo_demo/sub3_largebox_003",
        "authored:sit_down/chair_0",
        "climb_demo:mocap_climb_seq_0#1",
        "omomo_demo:a:b",
        "walk fast",
    ],
)
def test_parse_refuses_other_forms_naming_text_and_forms(text):
    with pytest.raises(ValueError) as exc:
        ClipRef.parse(text)
    assert repr(text) in str(exc.value) and ACCEPTED_FORMS in str(exc.value)


def test_constructor_refuses_unknown_kind_and_bad_clip():
    with pytest.raises(ValueError, match="kind 'amass'"):
        ClipRef("amass", "x")
    with pytest.raises(ValueError, match="non-empty name"):
        ClipRef("omomo_demo", "")
    with pytest.raises(ValueError, match="non-empty name"):
        ClipRef("authored", "sit_down/chair_0")


def test_record_names():
    assert split_record_name("omomo_demo/sub3_largebox_003") == (
        ClipRef("omomo_demo", "sub3_largebox_003"),
        "",
    )
    assert split_record_name("deepmimic/walk") == (ClipRef("deepmimic", "walk"), "")
    assert split_record_name("authored:sit_down/chair_0") == (ClipRef("authored", "sit_down"), "/chair_0")
    assert split_record_name("climb_demo/mocap_climb_seq_0#1") == (
        ClipRef("climb_demo", "mocap_climb_seq_0"),
        "#1",
    )
    assert ClipRef.from_record("climb_demo/mocap_climb_seq_0") == ClipRef.parse(
        "climb_demo:mocap_climb_seq_0"
    )
    for bad in ("synthetic/box_step", "walk", "omomo_demo:sub3_largebox_003"):
        with pytest.raises(ValueError, match="record name"):
            ClipRef.from_record(bad)


def test_clip_stem_never_raises():
    assert clip_stem("omomo_demo/sub3_largebox_003") == "sub3_largebox_003"
    assert clip_stem("omomo_demo:sub3_largebox_003") == "sub3_largebox_003"
    assert clip_stem("sub3_largebox_003") == "sub3_largebox_003"
    assert clip_stem("authored:sit_down/chair_0") == "sit_down"
    assert clip_stem("climb_demo/mocap_climb_seq_0#1") == "mocap_climb_seq_0"
    assert clip_stem("synthetic/box_step") == "box_step"


def test_clip_of_kind():
    for text in (
        "climb_demo:mocap_climb_seq_0",
        "climb_demo/mocap_climb_seq_0",
        "climb_demo/mocap_climb_seq_0#1",
        "mocap_climb_seq_0",
    ):
        assert clip_of_kind(text, "climb_demo") == "mocap_climb_seq_0"
    with pytest.raises(ValueError, match="is a omomo_demo clip"):
        clip_of_kind("omomo_demo:sub3_largebox_003", "climb_demo")


def test_shipped_config_clips_parse():
    from padhoi.rl.configuration_rl import load_recipe

    root = Path(__file__).resolve().parents[2] / "configs" / "experts"
    clips = []
    for f in sorted(root.glob("*.toml")):
        cfg = load_recipe(f.stem)
        clips += [*cfg.reference_clips, *cfg.rsi_clips]
    assert clips
    for c in clips:
        assert str(ClipRef.parse(c)) == c


def test_load_reference_refuses_unknown_kind_with_the_new_message():
    from padhoi.rl.training_reference import load_reference
    from padhoi.sim.configuration_sim import SimConfig

    for clips, rsi in ((("walk", "amass:CMU/01_01"), ()), (("walk",), ("omomo:sub3_largebox_003",))):
        bad = [c for c in (*clips, *rsi) if ":" in c][0]
        with pytest.raises(ValueError) as exc:
            load_reference(SimConfig(num_threads=1), clips, rsi)
        assert f"clip reference {bad!r}: use {ACCEPTED_FORMS}" in str(exc.value)
