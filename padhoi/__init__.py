"""padhoi: Policy-as-Data human–object interaction engine (domain library, no orchestration)."""

__version__ = "0.1.0"
