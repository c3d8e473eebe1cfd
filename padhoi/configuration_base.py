"""Base class for every component's pydantic config.

Each component keeps its config in ``configuration_<component>.py`` beside its modelling code
(LeRobot style). All configs reject unknown keys so a typo fails before any work starts.
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field
from pydantic.fields import FieldInfo

# Mark a field whose value cannot change a stage's output (a thread count):
# ``Field(..., json_schema_extra=NOT_HASHED)``. It is left out of artifact keys.
NOT_HASHED: dict[str, Any] = {"hashed": False}
# Mark a field that says *where* files go or come from (a checkpoint, cache or shipped-weights folder),
# not what is computed: ``location_field(...)``. It is left out of artifact keys (what matters of a
# folder's content joins the key by ``StageSpec.external_inputs`` fingerprints).
LOCATION: dict[str, Any] = {"location": True}


def location_field(*args: Any, **kwargs: Any) -> Any:
    """``pydantic.Field`` (same arguments) marked ``LOCATION``."""
    return Field(*args, json_schema_extra=dict(LOCATION), **kwargs)


def is_unkeyed(info: FieldInfo) -> bool:
    """True for a field marked ``NOT_HASHED`` or ``LOCATION``."""
    extra = info.json_schema_extra
    return isinstance(extra, dict) and (extra.get("hashed") is False or extra.get("location") is True)


def _key_value(value: Any, dumped: Any) -> Any:
    """The key form of a field value, given its ``model_dump(mode="json")`` form."""
    if isinstance(value, BaseModel):
        return key_dump(value)
    if isinstance(value, (list, tuple)) and isinstance(dumped, list) and len(value) == len(dumped):
        return [_key_value(v, d) for v, d in zip(value, dumped, strict=True)]
    if isinstance(value, Mapping) and isinstance(dumped, dict) and len(value) == len(dumped):
        return {k: _key_value(v, d) for (_, v), (k, d) in zip(value.items(), dumped.items(), strict=True)}
    return dumped


def key_dump(model: BaseModel) -> dict[str, Any]:
    """JSON-able dump of any pydantic model for artifact keys: unkeyed fields (``NOT_HASHED``,
    ``LOCATION``) are left out, at every nesting level."""
    data = model.model_dump(mode="json")
    fields = type(model).model_fields
    out = {k: v for k, v in data.items() if k not in fields}  # computed fields, if any
    for name, info in fields.items():
        if name in data and not is_unkeyed(info):
            out[name] = _key_value(getattr(model, name), data[name])
    return out


class StrictConfig(BaseModel):
    """Frozen, validated, unknown-key-rejecting config model."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)

    def key_dump(self) -> dict[str, Any]:
        """JSON-able dump for artifact keys: every field except those marked ``NOT_HASHED``/``LOCATION``."""
        return key_dump(self)


def merge_mappings(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``over`` applied onto ``base``: nested tables merge key by key, anything else (lists included) replaces."""
    out = dict(base)
    for k, v in over.items():
        out[k] = (
            merge_mappings(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) else v
        )
    return out


def load_toml_chain(
    path: Path, resolve: Callable[[str], Path], _chain: tuple[Path, ...] = ()
) -> dict[str, Any]:
    """A TOML file's tables with its ``extends = "<name>"`` parent (``resolve(name)`` -> its path) merged under it,
    recursively: the profile / recipe diff model. A file that extends itself, directly or through others, and a file
    that is not TOML raise a one-line ``ValueError`` naming the file."""
    path = Path(path).resolve()
    if path in _chain:
        loop = " -> ".join(p.stem for p in (*_chain, path))
        raise ValueError(f"{path}: 'extends' loops back to itself ({loop}); point it at another file")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML ({exc})") from exc
    parent = data.pop("extends", None)
    if parent is None:
        return data
    if not isinstance(parent, str) or not parent:
        raise ValueError(f"{path}: extends must be the name of another file, got {parent!r}")
    return merge_mappings(load_toml_chain(resolve(parent), resolve, (*_chain, path)), data)
