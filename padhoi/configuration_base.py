"""Base class for every component's pydantic config.

Each component keeps its config in ``configuration_<component>.py`` beside its modelling code
(LeRobot style). All configs reject unknown keys so a typo fails before any work starts.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class StrictConfig(BaseModel):
    """Frozen, validated, unknown-key-rejecting config model."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)
