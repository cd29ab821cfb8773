"""Tensor files: named numpy arrays plus JSON metadata in one checksummed file.

A thin layer over the native store (``ls_store.h``): ``save`` writes atomically
(temporary file in the same folder, fsync, rename), ``load`` validates the
magic, the format version, every size and every checksum before returning
anything.  Damaged or incompatible files raise :class:`locostyle.ModelError`
(a ``ValueError``) with a message that names the file and what is wrong;
I/O problems (missing file, a folder, permissions, a full disk) raise
``OSError``.

Names are strings; a prefix such as ``"vae/leftStance/"`` namespaces the
entries of one model inside a file holding many (see :func:`with_prefix`).
"""
from __future__ import annotations

import json
import os
from typing import Any, Dict, Mapping, Tuple

import numpy as np

from . import _native
from ._native import ModelError

FORMAT_VERSION: int = _native.STORE_VERSION

_DTYPE_CODES = {np.dtype(np.float32): 1, np.dtype(np.int32): 2, np.dtype(np.uint8): 3}
_CODE_DTYPES = {code: dt for dt, code in _DTYPE_CODES.items()}

__all__ = ["save", "load", "with_prefix", "FORMAT_VERSION", "ModelError"]


def _as_storable(name: str, value: Any) -> np.ndarray:
    """The C-contiguous float32/int32/uint8 array to write for one entry."""
    arr = np.asarray(value)
    if arr.dtype == np.bool_:
        arr = arr.astype(np.uint8)
    elif arr.dtype.kind == "f" and arr.dtype != np.float32:
        arr = arr.astype(np.float32)
    elif arr.dtype.kind in "iu" and arr.dtype not in _DTYPE_CODES:
        info = np.iinfo(np.int32)
        if arr.size and (arr.min() < info.min or arr.max() > info.max):
            raise ValueError(f"tensor {name!r}: integer values do not fit in int32")
        arr = arr.astype(np.int32)
    if arr.dtype not in _DTYPE_CODES:
        raise ValueError(f"tensor {name!r}: dtype {arr.dtype} cannot be stored (float32, int32 or uint8)")
    return arr if arr.flags.c_contiguous else arr.copy(order="C")  # keeps 0-d shapes


def save(path: "str | os.PathLike[str]", tensors: Mapping[str, Any], metadata: Mapping[str, Any] | None = None) -> None:
    """Write ``tensors`` (name -> array) and ``metadata`` (a JSON-serialisable
    dict) to ``path`` atomically.  Float arrays are stored as float32, integer
    arrays as int32 (uint8 and bool as uint8).  The previous file at ``path``
    stays intact if anything fails."""
    entries = []
    keep = []
    for name, value in tensors.items():
        if not isinstance(name, str):
            raise TypeError(f"tensor names must be str, got {type(name).__name__}")
        arr = _as_storable(name, value)
        keep.append(arr)
        entries.append((name, _DTYPE_CODES[arr.dtype], arr.shape, arr.reshape(-1).view(np.uint8)))
    meta = json.dumps(dict(metadata or {}), ensure_ascii=False, allow_nan=False, sort_keys=True)
    _native.store_save(os.fspath(path), entries, meta)


def load(path: "str | os.PathLike[str]") -> Tuple[Dict[str, np.ndarray], Dict[str, Any]]:
    """Read a store file: ``(tensors, metadata)``.  Each array is a writable
    numpy array over its own bytes of one buffer holding the file, read once (no
    copy; the buffer lives as long as any of its arrays)."""
    path = os.fspath(path)
    entries, meta = _native.store_load(path)
    tensors: Dict[str, np.ndarray] = {}
    for name, code, shape, data in entries:
        tensors[name] = np.frombuffer(data, dtype=_CODE_DTYPES[code]).reshape(shape)
    try:
        metadata = json.loads(meta) if meta else {}
    except json.JSONDecodeError as exc:
        raise ModelError(f"'{path}': the metadata is not valid JSON ({exc})") from None
    if not isinstance(metadata, dict):
        raise ModelError(f"'{path}': the metadata is a JSON {type(metadata).__name__}, expected an object")
    return tensors, metadata


def with_prefix(tensors: Mapping[str, np.ndarray], prefix: str, strip: bool = True) -> Dict[str, np.ndarray]:
    """The entries whose names start with ``prefix`` (the prefix removed when ``strip``)."""
    return {(k[len(prefix):] if strip else k): v for k, v in tensors.items() if k.startswith(prefix)}
