"""Prefect orchestration of padhoi stages: thin glue, no domain math."""

import os as _os

# Sensible local defaults; any value the user exported wins.
_os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
_os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "120")
_os.environ.setdefault("PREFECT_LOGGING_LEVEL", "WARNING")
