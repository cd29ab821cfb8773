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

16-bit storage: a ``numpy.float16`` array is stored as IEEE half, a float
array wrapped in :class:`BFloat16` as bfloat16 (rounded to nearest even); such
files are store format version 2 (files without them stay version 1, and both
are read).  ``load`` widens both to float32 by default (the one copy of those
tensors); every other tensor is a view into the one buffer the file was read
into (no per-tensor copy); the widened ones share one second buffer.
"""
from __future__ import annotations

import json
import os
from typing import Any, Dict, Mapping, Optional, Tuple

import numpy as np

from . import _native
from ._native import ModelError

FORMAT_VERSION: int = _native.STORE_VERSION

_DTYPE_CODES = {np.dtype(np.float32): 1, np.dtype(np.int32): 2, np.dtype(np.uint8): 3,
                np.dtype(np.float16): 5}
BF16_CODE = 4
_CODE_DTYPES = {code: dt for dt, code in _DTYPE_CODES.items()}
_CODE_DTYPES[BF16_CODE] = np.dtype(np.uint16)   # the bits; widened by bf16_to_float32
#: dtype names of the codes (as ``locostyle info`` prints them)
DTYPE_NAMES = {1: "float32", 2: "int32", 3: "uint8", BF16_CODE: "bfloat16", 5: "float16"}

__all__ = ["save", "load", "with_prefix", "BFloat16", "float32_to_bf16", "bf16_to_float32",
           "float32_to_float16", "float16_to_float32",
           "FORMAT_VERSION", "ModelError"]


class BFloat16:
    """Marks a float array to be saved as bfloat16: ``save(path, {"w": BFloat16(w)})``."""

    def __init__(self, array: Any):
        self.array = np.ascontiguousarray(array, dtype=np.float32)


def _narrow(x: Any, code: int) -> np.ndarray:
    """float32 values rounded to nearest even as float16 / bfloat16 bits (in C)."""
    src = np.ascontiguousarray(x, dtype=np.float32)
    out = np.empty(src.shape, dtype=np.float16 if code == 5 else np.uint16)
    _native.store_convert(src.reshape(-1), code, src.size, out.reshape(-1), False)
    return out


def _widen(bits: np.ndarray, code: int) -> np.ndarray:
    """float32 values of float16 / bfloat16 bits (exact; in C)."""
    src = np.ascontiguousarray(bits)
    out = np.empty(src.shape, dtype=np.float32)
    _native.store_convert(src.reshape(-1), code, src.size, out.reshape(-1), True)
    return out


def float32_to_bf16(x: Any) -> np.ndarray:
    """The bfloat16 bits (uint16) of float32 values, rounded to nearest even (NaN stays NaN)."""
    return _narrow(x, BF16_CODE)


def bf16_to_float32(bits: np.ndarray) -> np.ndarray:
    """float32 values of bfloat16 bits (exact: bfloat16 is float32's upper half)."""
    return _widen(np.asarray(bits, dtype=np.uint16), BF16_CODE)


def float32_to_float16(x: Any) -> np.ndarray:
    """float16 of float32 values, rounded to nearest even (beyond 65504: infinity),
    as ``numpy.astype`` does, only faster."""
    return _narrow(x, 5)


def float16_to_float32(h: np.ndarray) -> np.ndarray:
    """float32 values of float16 ones (exact)."""
    return _widen(np.asarray(h, dtype=np.float16), 5)


def _as_storable(name: str, value: Any) -> np.ndarray:
    """The C-contiguous float32/int32/uint8 array to write for one entry."""
    arr = np.asarray(value)
    if arr.dtype == np.float16:
        return np.ascontiguousarray(arr)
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
        raise ValueError(f"tensor {name!r}: dtype {arr.dtype} cannot be stored "
                         "(float32, float16, bfloat16, int32 or uint8)")
    return arr if arr.flags.c_contiguous else arr.copy(order="C")  # keeps 0-d shapes


def save(path: "str | os.PathLike[str]", tensors: Mapping[str, Any], metadata: Mapping[str, Any] | None = None) -> None:
    """Write ``tensors`` (name -> array) and ``metadata`` (a JSON-serialisable
    dict) to ``path`` atomically.  Float arrays are stored as float32, integer
    arrays as int32 (uint8 and bool as uint8).  The previous file at ``path``
    stays intact if anything fails.  ``numpy.float16`` arrays are stored as
    float16, :class:`BFloat16` ones as bfloat16."""
    entries = []
    keep = []
    for name, value in tensors.items():
        if not isinstance(name, str):
            raise TypeError(f"tensor names must be str, got {type(name).__name__}")
        if isinstance(value, BFloat16):
            arr, code = float32_to_bf16(value.array), BF16_CODE
        else:
            arr = _as_storable(name, value)
            code = _DTYPE_CODES[arr.dtype]
        keep.append(arr)
        entries.append((name, code, arr.shape, arr.reshape(-1).view(np.uint8)))
    meta = json.dumps(dict(metadata or {}), ensure_ascii=False, allow_nan=False, sort_keys=True)
    _native.store_save(os.fspath(path), entries, meta)


def load(path: "str | os.PathLike[str]", widen: bool = True,
         stored: Optional[Dict[str, Tuple[str, int]]] = None
         ) -> Tuple[Dict[str, np.ndarray], Dict[str, Any]]:
    """Read a store file: ``(tensors, metadata)``.  Every array is a writable
    numpy view of the one buffer the file was read into (no per-tensor copy),
    except the 16-bit ones with ``widen`` (the default): float16 and bfloat16
    tensors are widened to float32 (their one copy).  Without ``widen`` they
    are float16 arrays and uint16 arrays of bfloat16 bits.  ``stored``, when
    given, is filled with ``name -> (dtype name, bytes in the file)``."""
    path = os.fspath(path)
    data, wide, entries, meta = _native.store_load(path, bool(widen))
    tensors: Dict[str, np.ndarray] = {}
    for name, code, shape, offset, nbytes, wide_offset in entries:
        dt = _CODE_DTYPES[code]
        if wide_offset >= 0:   # a 16-bit float tensor widened in C into one shared buffer
            arr = np.frombuffer(wide, dtype=np.float32, count=nbytes // 2, offset=wide_offset)
        else:
            arr = np.frombuffer(data, dtype=dt, count=nbytes // dt.itemsize, offset=offset)
        tensors[name] = arr.reshape(shape)
        if stored is not None:
            stored[name] = (DTYPE_NAMES[code], int(nbytes))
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
