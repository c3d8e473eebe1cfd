"""The one progress bar of the domain library: tqdm on a terminal, nothing in logs and pipes.

``progress_bar(..., enabled=False)`` is off; enabled, it draws only when stderr is a TTY (tqdm's ``disable=None``),
so redirected runs and Prefect logs never fill with carriage-return bar frames.
"""

from __future__ import annotations

from typing import Any

from tqdm.auto import tqdm


def progress_bar(iterable: Any = None, *, enabled: bool = True, **kwargs: Any) -> tqdm:
    """``tqdm(iterable, **kwargs)`` that is silent when ``enabled`` is False or stderr is not a terminal."""
    return tqdm(iterable, disable=None if enabled else True, **kwargs)


__all__ = ["progress_bar"]
