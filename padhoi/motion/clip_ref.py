"""Clip references (``kind:clip`` strings in configs) and the record names made from them, parsed in one place.

A clip reference names one motion clip a training config plays back (``reference_clips``, ``rsi_clips``,
``rollouts.held_starts``):

- a bare DeepMimic name (``walk``) or ``deepmimic:walk``;
- ``omomo_demo:<clip>`` (installed OMOMO demo mocap, e.g. ``omomo_demo:sub3_largebox_003``);
- ``authored:<clip>`` (motion authored from the objects' chairs, ``padhoi.sim.authored``, e.g. ``authored:sit_down``);
- ``climb_demo:<clip>`` or ``climb_demo:all`` (climbing mocap by IK, ``padhoi.sim.climb_reference``).

Records made from a clip are named with a slash: ``<source>/<clip>`` (loaders: ``omomo_demo/sub3_largebox_003``,
``deepmimic/walk``), ``authored:<clip>/<object id>`` and ``climb_demo/<clip>#<k>`` (the k-th climb in a clip);
:func:`split_record_name` / :meth:`ClipRef.from_record` / :func:`clip_stem` read them back.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

DEEPMIMIC, OMOMO_DEMO, AUTHORED, CLIMB_DEMO = "deepmimic", "omomo_demo", "authored", "climb_demo"
CLIP_KINDS: tuple[str, ...] = (DEEPMIMIC, OMOMO_DEMO, AUTHORED, CLIMB_DEMO)
ACCEPTED_FORMS = (
    "a DeepMimic name (e.g. 'walk'), 'omomo_demo:<clip>', 'authored:<clip>', "
    "'climb_demo:<clip>' or 'climb_demo:all'"
)
_CLIP = re.compile(r"[^\s:/#]+")  # clip names are file stems: no separators of references or record names


@dataclass(frozen=True)
class ClipRef:
    """One clip of one kind (``CLIP_KINDS``); ``str()`` gives the config form (a bare name for DeepMimic clips)."""

    kind: str
    clip: str

    def __post_init__(self) -> None:
        if self.kind not in CLIP_KINDS:
            raise ValueError(f"clip reference kind {self.kind!r}: use one of {list(CLIP_KINDS)}")
        if not _CLIP.fullmatch(self.clip):
            raise ValueError(
                f"clip reference {self.kind}:{self.clip!r}: the clip must be a non-empty name without "
                "':', '/', '#' or whitespace"
            )

    @classmethod
    def parse(cls, text: str, default_kind: str = DEEPMIMIC) -> ClipRef:
        """``kind:clip`` or a bare clip name (of ``default_kind``, DeepMimic unless told); anything else raises a
        ``ValueError`` naming ``text`` and the accepted forms."""
        kind, sep, clip = str(text).partition(":")
        if not sep:
            kind, clip = default_kind, kind
        if kind not in CLIP_KINDS or not _CLIP.fullmatch(clip):
            raise ValueError(f"clip reference {text!r}: use {ACCEPTED_FORMS}")
        return cls(kind, clip)

    @classmethod
    def from_record(cls, name: str) -> ClipRef:
        """The clip a record named ``name`` was made from (module docstring), e.g. ``omomo_demo/sub3_largebox_003``
        -> ``omomo_demo:sub3_largebox_003``, ``authored:sit_down/chair_0`` -> ``authored:sit_down``,
        ``climb_demo/mocap_climb_seq_0#1`` -> ``climb_demo:mocap_climb_seq_0``."""
        return split_record_name(name)[0]

    @property
    def is_all(self) -> bool:
        """``climb_demo:all``: every installed clip of the kind."""
        return self.kind == CLIMB_DEMO and self.clip == "all"

    def __str__(self) -> str:
        return self.clip if self.kind == DEEPMIMIC else f"{self.kind}:{self.clip}"


def split_record_name(name: str) -> tuple[ClipRef, str]:
    """A record name -> (the :class:`ClipRef` it was made from, the rest: ``'/<object id>'`` of an authored clip,
    ``'#<k>'`` of a climb segment, else ``''``); a ``ValueError`` when the name's source is not a clip kind."""
    text = str(name)
    if text.startswith(f"{AUTHORED}:"):
        clip, sep, obj = text[len(AUTHORED) + 1 :].partition("/")
        return ClipRef(AUTHORED, clip), sep + obj
    source, sep, rest = text.partition("/")
    if not sep or source not in CLIP_KINDS:
        raise ValueError(
            f"record name {text!r}: expected '<kind>/<clip>' or 'authored:<clip>/<object id>' with a kind "
            f"in {list(CLIP_KINDS)}"
        )
    clip, hash_, k = rest.partition("#")
    return ClipRef(source, clip), hash_ + k


def clip_of_kind(text: str, kind: str) -> str:
    """The clip of kind ``kind`` that ``text`` names: a reference ``<kind>:<clip>``, a record name
    ``<kind>/<clip>[#<k>]`` or a bare clip name; a ``ValueError`` when it names another kind."""
    try:
        ref = ClipRef.from_record(text)
    except ValueError:
        ref = ClipRef.parse(text, default_kind=kind)
    if ref.kind != kind:
        raise ValueError(
            f"clip {text!r} is a {ref.kind} clip: use '{kind}:<clip>', '{kind}/<clip>' or a bare {kind} "
            "clip name"
        )
    return ref.clip


def clip_stem(name: str) -> str:
    """The clip name inside any record name or clip reference, never raising: ``authored:<clip>/<object id>`` ->
    ``<clip>``; otherwise the text after the last ``':'`` and the last ``'/'``, without a ``'#<k>'`` segment suffix
    (``omomo_demo/sub3_largebox_003``, ``omomo_demo:sub3_largebox_003`` and ``sub3_largebox_003`` ->
    ``sub3_largebox_003``; ``climb_demo/mocap_climb_seq_0#1`` -> ``mocap_climb_seq_0``)."""
    text = str(name)
    if text.startswith(f"{AUTHORED}:"):
        return text[len(AUTHORED) + 1 :].partition("/")[0]
    return text.rpartition(":")[2].rpartition("/")[2].partition("#")[0]


__all__ = [
    "ACCEPTED_FORMS",
    "AUTHORED",
    "CLIMB_DEMO",
    "CLIP_KINDS",
    "DEEPMIMIC",
    "OMOMO_DEMO",
    "ClipRef",
    "clip_of_kind",
    "clip_stem",
    "split_record_name",
]
