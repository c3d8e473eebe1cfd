"""Prefect orchestration of padhoi stages: thin glue, no domain math."""

import os as _os

# Sensible local defaults; any value the user exported wins.
_os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
_os.environ.setdefault(
    "PREFECT_SERVER_UI_SHOW_PROMOTIONAL_CONTENT", "false"
)  # no community modal on an offline UI
_os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "120")
# INFO reaches the Prefect API (the UI's Logs tab) while the terminal shows warnings only: the console handler is
# quiet, not the loggers (a WARNING logger level dropped every INFO line before the API handler saw it)
_os.environ.setdefault("PREFECT_LOGGING_LEVEL", "INFO")
_os.environ.setdefault("PREFECT_LOGGING_HANDLERS_CONSOLE_LEVEL", "WARNING")
