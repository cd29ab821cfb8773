"""Model files: one trained ConvAE, VAE or CVAE with everything needed to use it.

A model file is a :mod:`locostyle.store` file (magic, format version, CRC32
checksums, atomic save) holding

* tensor ``params``: every parameter of the network (flat float32),
* tensors ``mean`` and ``std`` (optional): the normalisation statistics of the
  network's inputs,
* metadata ``{"locostyle_model": {...}}``: ``format_version``, ``kind``
  (``"convae"``, ``"vae"`` or ``"cvae"``), ``config`` (all sizes),
  ``num_params``, ``style`` (the style name, ``"neutral"`` for plain VAEs),
  ``skeleton_fingerprint`` and ``training`` (free-form: epochs, losses...).

The same layout can live under a name prefix inside a bigger store (the style
library): :func:`to_entries` / :func:`from_entries` do that part, and
:func:`save` / :func:`load` wrap them for a file of its own.

Loading checks the kind, the version, the sizes, the parameter count, the
statistics and (when asked) the skeleton fingerprint, and raises
:class:`locostyle.ModelError` naming the file and what does not match.
"""
from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass, field
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import nn, store
from ._native import ModelError

#: Version of the model layout inside the store (independent of the store's own version).
FORMAT_VERSION = 1
KINDS = ("convae", "vae", "cvae")
META_KEY = "locostyle_model"

Model = Union[nn.ConvAE, nn.VAE]

__all__ = ["save", "load", "to_entries", "from_entries", "LoadedModel", "skeleton_fingerprint",
           "FORMAT_VERSION", "ModelError"]


@dataclass
class LoadedModel:
    """A model read back from a file, with what was saved beside it."""

    model: Model
    kind: str
    mean: Optional[np.ndarray] = None
    std: Optional[np.ndarray] = None
    style: str = "neutral"
    skeleton_fingerprint: Optional[str] = None
    training: Dict[str, Any] = field(default_factory=dict)
    metadata: Dict[str, Any] = field(default_factory=dict)


def skeleton_fingerprint(joint_names: Sequence[str], parents: Sequence[int],
                         offsets: Optional[np.ndarray] = None) -> str:
    """A short stable id of a skeleton: SHA-256 over the joint names, the parent
    indices and (when given) the bone offsets rounded to 0.1 mm (in metres)."""
    h = hashlib.sha256()
    for name, parent in zip(joint_names, parents):
        h.update(f"{name}:{int(parent)};".encode("utf-8"))
    if len(joint_names) != len(parents):
        raise ValueError(f"{len(joint_names)} joint names but {len(parents)} parents")
    if offsets is not None:
        off = np.round(np.asarray(offsets, dtype=np.float64) * 1e4).astype(np.int64)
        if off.shape != (len(joint_names), 3):
            raise ValueError(f"offsets must have shape ({len(joint_names)}, 3), got {off.shape}")
        h.update(off.tobytes())
    return h.hexdigest()[:16]


def _model_kind(model: Model, kind: Optional[str]) -> str:
    if isinstance(model, nn.ConvAE):
        natural = ("convae",)
    elif isinstance(model, nn.VAE):
        natural = ("vae", "cvae")
    else:
        raise ValueError(f"cannot save a {type(model).__name__}: need locostyle.nn.ConvAE or VAE")
    if kind is None:
        return natural[0]
    if kind not in natural:
        raise ValueError(f"kind {kind!r} does not fit a {type(model).__name__} (use {' or '.join(natural)})")
    return kind


def _check_stats(mean, std, where: str) -> Tuple[Optional[np.ndarray], Optional[np.ndarray]]:
    if (mean is None) != (std is None):
        raise ValueError(f"{where}: give both mean and std, or neither")
    if mean is None:
        return None, None
    mean = np.ascontiguousarray(mean, dtype=np.float32)
    std = np.ascontiguousarray(std, dtype=np.float32)
    if mean.shape != std.shape:
        raise ValueError(f"{where}: mean {mean.shape} and std {std.shape} differ in shape")
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(std)) and np.all(std > 0)):
        raise ValueError(f"{where}: mean must be finite and std finite and > 0")
    return mean, std


def to_entries(model: Model, prefix: str = "", *, kind: Optional[str] = None, mean=None, std=None,
               style: Optional[str] = None, skeleton_fingerprint: Optional[str] = None,
               training: Optional[Mapping[str, Any]] = None) -> Tuple[Dict[str, np.ndarray], Dict[str, Any]]:
    """The tensors (names under ``prefix``) and the metadata dict of one model."""
    kind = _model_kind(model, kind)
    mean, std = _check_stats(mean, std, "model statistics")
    if kind == "convae" and mean is not None and mean.shape != (model.channels,):
        raise ValueError(f"ConvAE statistics must have shape ({model.channels},), got {mean.shape}")
    if kind == "cvae" and not style:
        raise ValueError("a cvae model needs its style name")
    tensors = {prefix + "params": np.array(model.params, dtype=np.float32, copy=True)}
    if mean is not None:
        tensors[prefix + "mean"] = mean
        tensors[prefix + "std"] = std
    meta = {
        "format_version": FORMAT_VERSION,
        "kind": kind,
        "config": model.config,
        "num_params": int(model.num_params),
        "style": style or ("neutral" if kind == "vae" else None),
        "skeleton_fingerprint": skeleton_fingerprint,
        "training": _json_safe(dict(training or {})),
    }
    return tensors, meta


def _need(cond: bool, where: str, what: str) -> None:
    if not cond:
        raise ModelError(f"{where}: {what}")


def _int_field(cfg: Mapping[str, Any], key: str, where: str, lo: int = 1, hi: int = 1 << 24) -> int:
    v = cfg.get(key)
    _need(isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi, where,
          f"config field '{key}' must be an integer in {lo}..{hi}, got {v!r}")
    return v


def _check_size(kind: str, cfg: Mapping[str, Any], at_least: int, available: int, where: str) -> None:
    """Refuse a config that needs more parameters than the file holds before building it
    (a small crafted file must not make loading allocate gigabytes)."""
    _need(at_least <= available, where,
          f"the {kind} config {cfg} needs at least {at_least} parameters but tensor 'params' "
          f"holds {available} (the model is not built)")


def _build(kind: str, cfg: Any, where: str, available: int) -> Model:
    _need(isinstance(cfg, dict), where, "model config is missing")
    if kind == "convae":
        c = {k: _int_field(cfg, k, where) for k in ("channels", "filters", "kernel", "window")}
        d = cfg.get("dropout", 0.0)
        _need(isinstance(d, (int, float)) and 0.0 <= d < 1.0, where, f"config field 'dropout' is {d!r}")
        # encoder and decoder convolution weights alone
        _check_size(kind, cfg, 2 * c["channels"] * c["filters"] * c["kernel"], available, where)
        try:
            return nn.ConvAE(dropout=float(d), **c)
        except ValueError as exc:
            raise ModelError(f"{where}: invalid ConvAE config {cfg}: {exc}") from None
    hidden = cfg.get("hidden")
    _need(isinstance(hidden, list) and 1 <= len(hidden) <= 8
          and all(isinstance(w, int) and not isinstance(w, bool) and 1 <= w <= 1 << 20 for w in hidden),
          where, f"config field 'hidden' must be a list of 1..8 widths, got {hidden!r}")
    input_dim = _int_field(cfg, "input_dim", where)
    # the first encoder and the last decoder weight matrices alone
    _check_size(kind, cfg, 2 * input_dim * hidden[0], available, where)
    try:
        return nn.VAE(input_dim=input_dim, hidden=tuple(hidden),
                      latent=_int_field(cfg, "latent", where))
    except ValueError as exc:
        raise ModelError(f"{where}: invalid VAE config {cfg}: {exc}") from None


def from_entries(tensors: Mapping[str, np.ndarray], meta: Any, prefix: str = "", *, where: str = "model",
                 expect_kind: Union[None, str, Sequence[str]] = None,
                 expect_fingerprint: Optional[str] = None,
                 expect_config: Optional[Mapping[str, Any]] = None) -> LoadedModel:
    """Rebuild one model from its tensors (under ``prefix``) and metadata; ``where``
    names the file (and entry) in error messages."""
    _need(isinstance(meta, dict), where, "not a LocoStyle model (no model metadata)")
    version = meta.get("format_version")
    _need(isinstance(version, int), where, "model metadata has no format version")
    _need(version == FORMAT_VERSION, where,
          f"unsupported model format version {version} (this build reads version {FORMAT_VERSION})")
    kind = meta.get("kind")
    _need(kind in KINDS, where, f"unknown model kind {kind!r} (expected one of {', '.join(KINDS)})")
    if expect_kind is not None:
        kinds = (expect_kind,) if isinstance(expect_kind, str) else tuple(expect_kind)
        _need(kind in kinds, where, f"holds a {kind} model, expected {' or '.join(kinds)}")
    fp = meta.get("skeleton_fingerprint")
    if expect_fingerprint is not None:
        _need(fp == expect_fingerprint, where,
              f"was trained for skeleton fingerprint {fp!r}, expected {expect_fingerprint!r} "
              "(a different skeleton)")
    cfg = meta.get("config")
    if expect_config is not None:
        for k, v in expect_config.items():
            got = cfg.get(k) if isinstance(cfg, dict) else None
            if isinstance(v, tuple):
                v = list(v)
            _need(got == v, where, f"config '{k}' is {got!r}, expected {v!r}")
    params = tensors.get(prefix + "params")
    _need(params is not None, where, f"tensor '{prefix}params' is missing")
    model = _build(kind, cfg, where, int(params.size))
    _need(params.dtype == np.float32 and params.ndim == 1, where,
          f"tensor '{prefix}params' must be a float32 vector, got {params.dtype} {params.shape}")
    _need(meta.get("num_params") == params.size, where,
          f"tensor '{prefix}params' has {params.size} values but the metadata says {meta.get('num_params')}")
    _need(params.size == model.num_params, where,
          f"tensor '{prefix}params' has {params.size} values; the {kind} config {cfg} needs {model.num_params}")
    _need(bool(np.all(np.isfinite(params))), where, f"tensor '{prefix}params' contains NaN or infinite values")
    model.params[:] = params
    mean, std = tensors.get(prefix + "mean"), tensors.get(prefix + "std")
    _need((mean is None) == (std is None), where, "has only one of the normalisation tensors mean and std")
    if mean is not None:
        _need(mean.shape == std.shape and mean.dtype == np.float32 and std.dtype == np.float32, where,
              f"normalisation mean {mean.shape} and std {std.shape} must be float32 of one shape")
        _need(bool(np.all(np.isfinite(mean)) and np.all(np.isfinite(std)) and np.all(std > 0)), where,
              "normalisation statistics must be finite with std > 0")
        if kind == "convae":
            _need(mean.shape == (model.channels,), where,
                  f"normalisation statistics have shape {mean.shape}, the ConvAE needs ({model.channels},)")
    style = meta.get("style") or ("neutral" if kind != "convae" else "")
    training = meta.get("training") if isinstance(meta.get("training"), dict) else {}
    return LoadedModel(model=model, kind=kind, mean=mean, std=std, style=style, skeleton_fingerprint=fp,
                       training=training, metadata=meta)


def save(path: "str | os.PathLike[str]", model: Model, *, kind: Optional[str] = None, mean=None, std=None,
         style: Optional[str] = None, skeleton_fingerprint: Optional[str] = None,
         training: Optional[Mapping[str, Any]] = None) -> None:
    """Save one model to its own file, atomically (the old file survives any failure)."""
    tensors, meta = to_entries(model, kind=kind, mean=mean, std=std, style=style,
                               skeleton_fingerprint=skeleton_fingerprint, training=training)
    store.save(path, tensors, {META_KEY: meta})


def load(path: "str | os.PathLike[str]", *, expect_kind: Union[None, str, Sequence[str]] = None,
         expect_fingerprint: Optional[str] = None,
         expect_config: Optional[Mapping[str, Any]] = None) -> LoadedModel:
    """Load a model file written by :func:`save`; damaged or mismatching files raise ModelError."""
    where = f"'{os.fspath(path)}'"
    tensors, meta = store.load(path)
    if META_KEY not in meta:
        raise ModelError(f"{where} is a LocoStyle store but not a model file (no '{META_KEY}' metadata)")
    return from_entries(tensors, meta[META_KEY], where=where, expect_kind=expect_kind,
                        expect_fingerprint=expect_fingerprint, expect_config=expect_config)


def _json_safe(obj: Any) -> Any:
    """Training info with numpy values turned into plain JSON values (NaN -> None)."""
    if obj is None:
        return None
    if isinstance(obj, Mapping):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        return _json_safe(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
