"""Data-only readers for the pickle-based files padhoi takes from users (SECURITY.md, "trust boundary").

A pickle names callables that the reader calls; ``pickle.load`` / ``joblib.load`` / ``torch.load(weights_only=False)``
therefore run whatever a swapped file names (``os.system``, ...). Every reader here resolves names only through an
explicit allow-list: numpy arrays / dtypes / scalars (the reconstruct functions pickle and joblib use), containers
(dict, list, tuple, set) and scalars (str, bytes, int, float, bool, None). Anything else is refused with one line
naming the file and the object (:class:`UnsafeDataError`). Format-specific callers may add a few classes, usually
as :class:`Opaque` stand-ins that keep the pickled state as data and run none of the class's code.

* :func:`load_pickle` -- a plain pickle (legacy SB3 ``vecnormalize.pkl``, SMPL ``.pkl`` model files);
* :func:`load_joblib` -- a joblib file (OMOMO ``*_joints24.p``), incl. joblib's ``NumpyArrayWrapper``;
* :func:`load_torch` -- ``torch.load(weights_only=True)`` plus the numpy allow-list (checkpoints written
  with numpy arrays inside, e.g. the shipped experts).
"""

from __future__ import annotations

import codecs
import contextlib
import os
import pickle
import re
import threading
from collections.abc import Iterator, Mapping
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

GlobalKey = tuple[str, str]  # (module, name) as written in the pickle


class UnsafeDataError(ValueError):
    """A data file names an object outside the allow-list (it would run code when loaded)."""


class Opaque:
    """Stand-in for an allow-listed class: keeps constructor arguments and pickled state as data
    (``args``, attributes from a state dict, else ``state``) and runs none of the real class's code."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs

    def __setstate__(self, state: Any) -> None:
        if isinstance(state, tuple) and len(state) == 2 and isinstance(state[1], dict):
            state = {**(state[0] or {}), **state[1]}  # (state, slotstate)
        if isinstance(state, dict) and all(isinstance(k, str) for k in state):
            self.__dict__.update(state)
        else:
            self.state = state


def opaque(*args: Any, **kwargs: Any) -> Opaque:
    """Stand-in for an allow-listed *function* (e.g. numpy's random-generator constructors): returns an Opaque."""
    return Opaque(*args, **kwargs)


def _latin1_encode(text: str, encoding: str = "latin1") -> bytes:
    """``_codecs.encode`` as protocol-2 pickles use it for bytes, restricted to latin-1 (no codec lookup)."""
    if not isinstance(text, str) or encoding.lower().replace("-", "") not in ("latin1", "iso88591"):
        raise UnsafeDataError(
            f"_codecs.encode({type(text).__name__}, {encoding!r}): only latin1 text is data"
        )
    return codecs.latin_1_encode(text)[0]


@cache
def data_globals() -> dict[GlobalKey, Any]:
    """The allow-list shared by every reader: numpy reconstruct helpers (numpy 1 and 2 module names) and builtins."""
    from numpy._core import multiarray, numeric

    out: dict[GlobalKey, Any] = {}
    for mod in ("numpy._core.multiarray", "numpy.core.multiarray"):
        out[(mod, "_reconstruct")] = multiarray._reconstruct
        out[(mod, "scalar")] = multiarray.scalar
    for mod in ("numpy._core.numeric", "numpy.core.numeric"):
        out[(mod, "_frombuffer")] = numeric._frombuffer
    out[("numpy", "ndarray")] = np.ndarray
    out[("numpy", "dtype")] = np.dtype
    for mod in ("builtins", "__builtin__"):
        for name, obj in (
            ("set", set),
            ("frozenset", frozenset),
            ("complex", complex),
            ("bytes", bytes),
            ("bytearray", bytearray),
        ):
            out[(mod, name)] = obj
    out[("_codecs", "encode")] = _latin1_encode
    return out


def _refusal(where: str, name: str, what: str, hint: str) -> UnsafeDataError:
    tail = f"; {hint}" if hint else ""
    return UnsafeDataError(
        f"{where}: refusing to load pickled object '{name}' from this {what} "
        f"(only arrays, dicts, lists and scalars are data){tail}"
    )


class _Restricted:
    """Mixin: ``find_class`` resolves (module, name) only through ``self._allowed``."""

    _allowed: Mapping[GlobalKey, Any]
    _where: str
    _what: str
    _hint: str

    def find_class(self, module: str, name: str) -> Any:
        try:
            return self._allowed[(module, name)]
        except (KeyError, TypeError):
            raise _refusal(self._where, f"{module}.{name}", self._what, self._hint) from None


class RestrictedUnpickler(_Restricted, pickle.Unpickler):
    """``pickle.Unpickler`` that resolves names only through the allow-list (see module docstring)."""

    def __init__(
        self,
        file: Any,
        where: str,
        allow: Mapping[GlobalKey, Any] | None = None,
        what: str = "pickle file",
        hint: str = "",
        encoding: str = "ASCII",
    ) -> None:
        super().__init__(file, encoding=encoding)
        self._allowed = {**data_globals(), **(allow or {})}
        self._where, self._what, self._hint = where, what, hint

    def persistent_load(self, pid: Any) -> Any:
        raise UnsafeDataError(f"{self._where}: persistent ids are not data in a {self._what}")


def load_pickle(
    path: str | os.PathLike,
    allow: Mapping[GlobalKey, Any] | None = None,
    what: str = "pickle file",
    hint: str = "",
    encoding: str = "ASCII",
) -> Any:
    """Unpickle ``path`` through :class:`RestrictedUnpickler` (``allow`` adds format-specific names)."""
    p = Path(path)
    with open(p, "rb") as fh:
        return RestrictedUnpickler(fh, str(p), allow, what, hint, encoding).load()


def load_joblib(
    path: str | os.PathLike, allow: Mapping[GlobalKey, Any] | None = None, what: str = "joblib file"
) -> Any:
    """``joblib.load`` (compressed or not, no mmap) with the allow-list plus joblib's own ``NumpyArrayWrapper``;
    files of joblib < 0.10 (companion ``.npy`` files) are refused."""
    from joblib import numpy_pickle as jnp

    p = Path(path)
    allowed = {**data_globals(), ("joblib.numpy_pickle", "NumpyArrayWrapper"): jnp.NumpyArrayWrapper}
    allowed.update(allow or {})

    class _SafeNumpyUnpickler(_Restricted, jnp.NumpyUnpickler):
        pass

    with open(p, "rb") as f, jnp._validate_fileobject_and_memmap(f, str(p), None) as (fobj, _):
        if isinstance(fobj, str):
            raise UnsafeDataError(
                f"{p}: written by joblib < 0.10 (companion files); re-save it with a current joblib"
            )
        unpickler = _SafeNumpyUnpickler(str(p), fobj, True, mmap_mode=None)
        unpickler._allowed, unpickler._where, unpickler._what, unpickler._hint = allowed, str(p), what, ""
        return unpickler.load()


@cache
def _torch_numpy_globals() -> list[Any]:
    """numpy reconstruct helpers for ``torch.serialization.safe_globals`` (numpy 1 names as aliases)."""
    from numpy._core import multiarray

    out: list[Any] = [multiarray._reconstruct, multiarray.scalar, np.ndarray, np.dtype, bytes]
    out += [
        (multiarray._reconstruct, "numpy.core.multiarray._reconstruct"),
        (multiarray.scalar, "numpy.core.multiarray.scalar"),
    ]
    # numpy 2 pickles a dtype as np.dtype(...) + BUILD, and torch builds only allow-listed types
    out += [
        type(np.dtype(t)) for t in ("?", "i1", "i2", "i4", "i8", "u1", "u2", "u4", "u8", "f2", "f4", "f8")
    ]
    return out


_GLOBAL_RE = re.compile(r"GLOBAL ([\w.]+)")


@contextlib.contextmanager
def _torch_numpy_allowed() -> Iterator[None]:
    """The numpy allow-list registered for ``torch.load(weights_only=True)``, once per process: torch's
    ``safe_globals`` context manager swaps a process-global list and is not thread-safe (measured: two expert parts
    loading in threads refused ``_reconstruct`` while the other's context had just restored the list)."""
    import torch

    with _TORCH_REGISTER_LOCK:
        global _TORCH_REGISTERED
        if not _TORCH_REGISTERED:
            torch.serialization.add_safe_globals(_torch_numpy_globals())
            _TORCH_REGISTERED = True
    yield


_TORCH_REGISTER_LOCK = threading.Lock()
_TORCH_REGISTERED = False


def load_torch(
    path: str | os.PathLike | Any, map_location: Any = "cpu", what: str = "torch checkpoint"
) -> Any:
    """``torch.load(path, weights_only=True)`` that also accepts numpy arrays/scalars (older padhoi checkpoints
    hold some); a file naming anything else raises :class:`UnsafeDataError` (never falls back to full pickle)."""
    import torch

    where = str(path)
    try:
        with _torch_numpy_allowed():
            return torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        m = _GLOBAL_RE.search(str(exc))
        if m is None:
            reason = str(exc).split("WeightsUnpickler error:")[-1].strip().splitlines()
            raise UnsafeDataError(
                f"{where}: refusing to load this {what} with torch.load(weights_only=True): "
                f"{reason[0] if reason else exc}"
            ) from None
        raise _refusal(
            where,
            m.group(1),
            what,
            "torch.load(weights_only=True) takes tensors, numbers, strings, lists, dicts",
        ) from None


__all__ = [
    "Opaque",
    "RestrictedUnpickler",
    "UnsafeDataError",
    "data_globals",
    "load_joblib",
    "load_pickle",
    "load_torch",
    "opaque",
]
