"""Base class for every component's pydantic config.

Each component keeps its config in ``configuration_<component>.py`` beside its modelling code
(LeRobot style). All configs reject unknown keys so a typo fails before any work starts.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict

# Mark a field whose value cannot change a stage's output (a cache location, a thread count):
# ``Field(..., json_schema_extra=NOT_HASHED)``. It is left out of artifact keys.
NOT_HASHED: dict[str, Any] = {"hashed": False}


def _key_value(value: Any) -> Any:
    if isinstance(value, StrictConfig):
        return value.key_dump()
    if isinstance(value, (list, tuple)):
        return [_key_value(v) for v in value]
    if isinstance(value, BaseModel):
        return value.model_dump(mode="json")
    return value


class StrictConfig(BaseModel):
    """Frozen, validated, unknown-key-rejecting config model."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)

    def key_dump(self) -> dict[str, Any]:
        """JSON-able dump for artifact keys: every field except those marked ``NOT_HASHED``."""
        data = self.model_dump(mode="json")
        for name, info in type(self).model_fields.items():
            extra = info.json_schema_extra
            if isinstance(extra, dict) and extra.get("hashed") is False:
                data.pop(name, None)
            elif isinstance(getattr(self, name), (StrictConfig, list, tuple)):
                data[name] = _key_value(getattr(self, name))
        return data
