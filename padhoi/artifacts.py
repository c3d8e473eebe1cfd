"""Artifact references a person can type on the command line, resolved to local folders.

Every CLI option that takes an artifact accepts a folder, ``<stage>:latest``, ``<stage>:<key prefix>`` or a unique key
prefix (as ``padhoi artifacts ls`` prints them). References are looked up in the store at ``$PADHOI_STORE`` or else
the default profile's ``store.root`` (``.padhoi/artifacts``).
"""

from __future__ import annotations

import os
from pathlib import Path

from storage import ArtifactStore

STORE_ENV = "PADHOI_STORE"


def default_store_root() -> str:
    """``$PADHOI_STORE``, else the default profile's ``store.root``."""
    if os.environ.get(STORE_ENV):
        return os.environ[STORE_ENV]
    from padhoi.pipeline import load_raw_profile

    return str(load_raw_profile("default").get("store", {}).get("root", ".padhoi/artifacts"))


def artifact_folder(text: str | Path, stage: str, store_root: str | None = None) -> Path:
    """The local folder of the ``stage`` artifact ``text`` names: an existing folder as is, else a store reference
    (``objects:latest``, ``objects:6a4cb2bd``, ``6a4cb2bd``) resolved and verified in ``store_root``."""
    path = Path(text).expanduser()
    if path.is_dir():
        return path
    raw = str(text)
    if raw.startswith(("/", ".", "~")) or raw.count("/") > 1:
        raise FileNotFoundError(
            f"{stage} artifact folder {raw} does not exist; give a folder, {stage}:latest or a key prefix "
            "(padhoi artifacts ls)"
        )
    store = ArtifactStore(store_root or default_store_root())
    return store.open_local(store.resolve(str(text), stage))


def artifact_parser(stage: str, as_path: bool = False):
    """A typer ``parser=`` for an option that takes a ``stage`` artifact: '' stays '' (option not given), anything
    else becomes the resolved folder (a ``str``, or a ``Path`` with ``as_path``); a bad reference is a usage error
    (exit 2) whose one line says what to give."""

    def parse(text: str) -> str | Path:
        if not text:
            return text
        try:
            folder = artifact_folder(text, stage)
        except (OSError, ValueError) as exc:
            import typer

            raise typer.BadParameter(str(exc)) from None
        return folder if as_path else str(folder)

    return parse


def artifact_option(stage: str, what: str, *names: str):
    """A required typer option taking a ``stage`` artifact (folder, ``stage:latest`` or a key prefix) as a Path."""
    import typer

    return typer.Option(
        ...,
        *names,
        help=f"{what}: folder, {stage}:latest or key prefix (padhoi artifacts ls)",
        parser=artifact_parser(stage, as_path=True),
    )


__all__ = ["artifact_folder", "artifact_option", "artifact_parser", "default_store_root", "STORE_ENV"]
