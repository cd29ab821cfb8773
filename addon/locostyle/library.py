"""The style library: ONE file with everything needed to generate motion.

Contents (a ``locostyle.store`` file, saved atomically):

* the convolutional autoencoder (``convae/params``) and the per-channel normalisation
  statistics (``norm/mean``, ``norm/std``);
* per primitive (e.g. ``walk_leftStance``): the neutral VAE (``vae/<p>/params``), its
  normalised training clips (``clips/<p>``, (n, 60, 66), kept so styles can be added
  later without the original files) and its real durations (``durations/<p>``, seconds);
* per style and primitive only what sampling reads: the CVAE decoder's hidden layers
  (``cvae/<style>/<p>/hidden``) and its linear output layer composed with the conv
  decoder into one motion map (``cvae/<style>/<p>/motion``, (H + 1, window x channels):
  the decoding of each hidden unit plus the offset row), so a step is
  z -> tanh layers -> motion in one product (the paper's decoder output layer is
  7,680 x 512, the motion map 512 x 3,960); the posterior pool, its durations and
  the residual correction; the style's duration model; the style's example file names
  and how each primitive's target was obtained (own instances or the whole-example
  fallback) live in the metadata. (Format version 2 stored the whole decoder,
  ``cvae/<style>/<p>/decoder``; such files still load and sample as before.)
* the motion graph of every action, the skeleton (canonical joint names, parents and
  T-pose offsets in metres) and the training settings.

Weights (the autoencoder, the VAEs, the clips and the styles' decoders) are stored as
``Library.weights``: ``"fp16"`` (IEEE half, the default: evaluator figures within noise
of float32, bench/RESULTS.md section library), ``"bf16"`` or ``"fp32"``; they are float32
in memory (widened once at load). Everything else stays float32.

``Library.load`` validates the file (``locostyle.ModelError`` names the file and what
is wrong); models are built lazily and cached.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import numpy as np

from . import skeleton as sk
from . import store
from ._native import ModelError
from .graph import MotionGraph, short_name

FORMAT = "locostyle-library"
FORMAT_VERSION = 3
#: library format versions this code reads (2: styles with whole decoders)
READ_VERSIONS = (2, 3)
NEUTRAL = "neutral"
#: how weight tensors can be stored, and the default (chosen by measurement)
WEIGHT_DTYPES = ("fp32", "fp16", "bf16")
DEFAULT_WEIGHTS = "fp16"


@dataclass
class Skeleton:
    """The canonical skeleton of a library (offsets in metres, a T-pose facing +Z)."""
    joint_names: List[str]
    parents: np.ndarray
    offsets: np.ndarray

    def bone_lengths(self) -> np.ndarray:
        return np.linalg.norm(self.offsets[1:], axis=1)


@dataclass
class DurationModel:
    """Log-normal step duration (seconds): log d ~ N(mean, std), clipped to [lo, hi]."""
    mean: float
    std: float
    lo: float
    hi: float

    @classmethod
    def fit(cls, durations, std_floor: float = 0.03) -> "DurationModel":
        d = np.asarray(durations, dtype=np.float64)
        d = d[np.isfinite(d) & (d > 0)]
        if d.size == 0:
            raise ValueError("duration model: no positive duration to fit")
        logs = np.log(d)
        return cls(float(logs.mean()), float(max(logs.std(), std_floor)),
                   float(d.min() * 0.8), float(d.max() * 1.25))

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        d = np.exp(self.mean + self.std * rng.standard_normal(n))
        return np.clip(d, self.lo, self.hi)

    def to_dict(self) -> dict:
        return {"mean": self.mean, "std": self.std, "lo": self.lo, "hi": self.hi}

    @classmethod
    def from_dict(cls, d) -> "DurationModel":
        return cls(float(d["mean"]), float(d["std"]), float(d["lo"]), float(d["hi"]))


@dataclass
class PrimitiveModel:
    """A primitive's neutral VAE parameters, training clips and durations."""
    name: str
    params: np.ndarray
    clips: np.ndarray          # (n, window, 66) normalised
    durations: np.ndarray      # (n,) seconds
    duration: DurationModel
    history: List[float] = field(default_factory=list)


@dataclass
class StyleModel:
    """A style: one CVAE per primitive, its timing and where its targets came from.
    decoders: per primitive the CVAE's decoder parameters (the tail of the flat VAE
    parameters, ``vae_decoder_size``); the encoder is the neutral VAE's."""
    name: str
    examples: List[str]
    alpha: float
    epochs: int
    decoders: Dict[str, np.ndarray]
    durations: Dict[str, DurationModel]
    target_source: Dict[str, str]   # primitive -> "instances (n)" | "whole example"
    seconds: float = 0.0
    history: Dict[str, List[float]] = field(default_factory=dict)  # primitive -> per-epoch total loss
    #: primitive -> (n, 2 * latent) posterior (mu | logvar) of the neutral training clips
    #: under the style's own CVAE encoder (the aggregate posterior sampling draws from);
    #: empty for libraries written before it existed (sampling then uses the prior)
    posteriors: Dict[str, np.ndarray] = field(default_factory=dict)
    #: primitive -> (n,) seconds: the duration of each posterior's step in this style
    pool_durations: Dict[str, np.ndarray] = field(default_factory=dict)
    #: primitive -> (window, 66) mean of (example instance - its autoencoder
    #: reconstruction), un-normalised: the feature space's bias on this style, added to
    #: every decoded step of the style (``Library.residual``)
    residuals: Dict[str, np.ndarray] = field(default_factory=dict)
    #: primitive -> (n, window, 66) the example's instances minus their mean,
    #: un-normalised: the style's own step-to-step variation, a share of which sampling
    #: adds to every decoded step (``synthesis.EXAMPLE_VARIATION``); empty for libraries
    #: written before it existed
    variations: Dict[str, np.ndarray] = field(default_factory=dict)
    #: primitive -> the lean decoder sampling uses (``MotionDecoder``); a style read
    #: from a version 2 file has ``decoders`` instead
    motion: Dict[str, "MotionDecoder"] = field(default_factory=dict)


@dataclass
class MotionDecoder:
    """A (C)VAE decoder composed with the conv decoder: latents z (n, latent) -> tanh
    hidden layers (``hidden``: the decoder's layers but the last, ls_nn.h layout: per
    layer W [out, in] then b [out]) -> ``motion`` (H + 1, window * channels): the conv
    decoding of each column of the output layer, and in the last row the decoding of
    its bias. Output: normalised motion windows, flattened (n, window * channels)."""
    sizes: List[int]           # latent, reversed(hidden): the hidden layers' widths
    hidden: np.ndarray         # float32 flat parameters of the hidden layers
    motion: np.ndarray         # float32 (H + 1, window * channels)

    def decode(self, z: np.ndarray) -> np.ndarray:
        """(n, window * channels) float32 normalised motion of latents z (n, latent)."""
        x = np.asarray(z, dtype=np.float32)
        off = 0
        for a, b in zip(self.sizes[:-1], self.sizes[1:]):
            w = self.hidden[off:off + a * b].reshape(b, a)
            off += a * b
            x = np.tanh(x @ w.T + self.hidden[off:off + b])
            off += b
        return x @ self.motion[:-1] + self.motion[-1]

    @classmethod
    def compose(cls, vae_config: dict, decoder: np.ndarray, convae) -> "MotionDecoder":
        """The lean decoder of a full decoder (the VAE parameters' tail,
        ``vae_decoder_size``) on this conv autoencoder."""
        dec = np.asarray(decoder, dtype=np.float32).reshape(-1)
        sizes = [int(vae_config["latent"])] + [int(h) for h in reversed(vae_config["hidden"])]
        d, h = int(vae_config["input_dim"]), sizes[-1]
        n_out = d * h + d
        w_out, b_out = dec[-n_out:-d].reshape(d, h), dec[-d:]
        c = convae.config
        maps = np.empty((h + 2, c["window"] // 2, c["filters"]), dtype=np.float32)
        maps[:h] = w_out.T.reshape(h, c["window"] // 2, c["filters"])
        maps[h] = b_out.reshape(c["window"] // 2, c["filters"])
        maps[h + 1] = 0.0                      # the conv decoder's own bias
        out = np.asarray(convae.decode(maps), dtype=np.float32).reshape(h + 2, -1)
        motion = out[:h + 1].copy()
        motion[:h] -= out[h + 1]
        return cls(sizes, np.ascontiguousarray(dec[:-n_out]), np.ascontiguousarray(motion))


def _round_weights(x: np.ndarray, weights: str) -> np.ndarray:
    """float32 values as they read back after storing them as ``weights``."""
    x = np.ascontiguousarray(x, dtype=np.float32)
    if weights == "fp16":
        h = store.float32_to_float16(x)
        return store.float16_to_float32(h) if np.isfinite(h).all() else x   # out of range: kept
    if weights == "bf16":
        return store.bf16_to_float32(store.float32_to_bf16(x))
    return x


def _stored_weights(x: np.ndarray, weights: str):
    """What ``store.save`` writes for a weight tensor stored as ``weights`` (float32
    where float16's range cannot hold it)."""
    x = np.ascontiguousarray(x, dtype=np.float32)
    if weights == "fp16":
        h = store.float32_to_float16(x)
        return h if np.isfinite(h).all() else x
    if weights == "bf16":
        return store.BFloat16(x)
    return x


def _part_of(name: str) -> Tuple[str, str]:
    """(part, item) of a tensor name for ``info``: ("neutral", "autoencoder"|"vae"|
    "clips"|"other") or ("style", STYLE)."""
    head = name.split("/", 1)[0]
    if head == "cvae":
        return "style", name.split("/")[1]
    return "neutral", {"convae": "autoencoder", "vae": "vae", "clips": "clips"}.get(head, "other")


class Library:
    """A trained style library (see the module doc)."""

    def __init__(self, *, convae_config: dict, convae_params: np.ndarray, norm_mean: np.ndarray,
                 norm_std: np.ndarray, vae_config: dict, primitives: Dict[str, PrimitiveModel],
                 graphs: Dict[str, MotionGraph], skeleton: Skeleton, frame_time: float,
                 settings: dict, styles: Optional[Dict[str, StyleModel]] = None,
                 training_files: Optional[List[str]] = None, timings: Optional[dict] = None,
                 smoothing: Optional[Dict[str, float]] = None, weights: str = DEFAULT_WEIGHTS):
        self.convae_config = dict(convae_config)
        self.convae_params = np.ascontiguousarray(convae_params, dtype=np.float32)
        self.norm_mean = np.asarray(norm_mean, dtype=np.float32)
        self.norm_std = np.asarray(norm_std, dtype=np.float32)
        self.vae_config = dict(vae_config)
        self.primitives = dict(primitives)
        self.graphs = dict(graphs)
        self.skeleton = skeleton
        self.frame_time = float(frame_time)
        self.settings = dict(settings)
        self.style_models: Dict[str, StyleModel] = dict(styles or {})
        self.training_files = list(training_files or [])
        self.timings = dict(timings or {})
        #: style -> Gaussian smoothing (frames) of its generated frames, calibrated to
        #: the jerk of its real motion (locostyle.calibration); absent: the default
        self.smoothing: Dict[str, float] = dict(smoothing or {})
        if weights not in WEIGHT_DTYPES:
            raise ValueError(f"weights must be one of {WEIGHT_DTYPES}, got {weights!r}")
        #: how save() stores the weight tensors ("fp16", "bf16" or "fp32")
        self.weights = weights
        #: tensor name -> (dtype, bytes) as read from the file (``info`` sizes)
        self.stored: Dict[str, Tuple[str, int]] = {}
        self.file_size: Optional[int] = None
        self.path: Optional[str] = None
        #: the library format version of the file it was read from (FORMAT_VERSION when new)
        self.version = FORMAT_VERSION
        self._convae = None
        #: models and values derived from the file's tensors, built once on first use
        #: (``derived``): (primitive, style) -> (C)VAE, (what, primitive, style) -> array
        self._derived: Dict[tuple, object] = {}

    # -- properties --------------------------------------------------------------------
    @property
    def styles(self) -> List[str]:
        """Style names, "neutral" first."""
        return [NEUTRAL] + sorted(self.style_models)

    @property
    def actions(self) -> List[str]:
        return sorted(self.graphs)

    def primitive_names(self, action: Optional[str] = None) -> List[str]:
        return sorted(p for p in self.primitives if action is None or p.startswith(action + "_"))

    def graph(self, action: str) -> MotionGraph:
        if action not in self.graphs:
            raise ValueError(f"library has no action '{action}'; it has {self.actions}")
        return self.graphs[action]

    def check_style(self, style: str) -> str:
        if style not in self.styles:
            where = f" ({self.path})" if self.path else ""
            raise ValueError(f"library{where} has no style '{style}'; styles: {self.styles}")
        return style

    # -- models ------------------------------------------------------------------------
    def convae(self):
        """The conv autoencoder (built once, parameters from the file)."""
        if self._convae is None:
            from . import nn
            c = self.convae_config
            _check_size("convae", 2 * c["channels"] * c["filters"] * c["kernel"], self.convae_params)
            m = nn.ConvAE(channels=c["channels"], filters=c["filters"], kernel=c["kernel"],
                          window=c["window"], dropout=c["dropout"], seed=0)
            _set_params(m, self.convae_params, "convae")
            self._convae = m
        return self._convae

    def derived(self, key: tuple, make):
        """The value derived under key (the last item a style name), built by make() the
        first time; replacing a style drops its values."""
        if key not in self._derived:
            self._derived[key] = make()
        return self._derived[key]

    def vae(self, primitive: str, style: str = NEUTRAL):
        """The (C)VAE of a primitive in a style (the neutral VAE for "neutral")."""
        def make():
            if primitive not in self.primitives:
                raise ValueError(f"library has no primitive '{primitive}'; it has "
                                 f"{sorted(self.primitives)}")
            self.check_style(style)
            params = self.primitives[primitive].params
            if style != NEUTRAL:
                decoders = self.style_models[style].decoders
                if primitive not in decoders and primitive in self.style_models[style].motion:
                    raise ValueError(f"style '{style}' keeps only its sampling decoder for "
                                     f"'{primitive}' (a lean library): use motion_decoder()")
                if primitive not in decoders:
                    raise ValueError(f"style '{style}' has no model for primitive '{primitive}'")
                params = np.array(params, dtype=np.float32, copy=True)
                n_dec = vae_decoder_size(self.vae_config)
                params[-n_dec:] = np.asarray(decoders[primitive]).reshape(-1)[-n_dec:]
            return make_vae(self.vae_config, params)
        return self.derived((primitive, style), make)

    def motion_decoder(self, primitive: str, style: str = NEUTRAL) -> Optional[MotionDecoder]:
        """The lean decoder (latents -> normalised motion) of a style's primitive, or None
        where sampling goes through the (C)VAE and the conv decoder (neutral, and styles
        read from a version 2 file)."""
        if style == NEUTRAL:
            return None
        self.check_style(style)
        return self.style_models[style].motion.get(primitive)

    def posterior(self, primitive: str, style: str = NEUTRAL) -> Optional[np.ndarray]:
        """(n, 2 * latent) posterior (mu | logvar) of the primitive's training clips under
        the style's (C)VAE encoder, or None where the library does not hold it (a style
        added by an older LocoStyle). The neutral one is computed once from the clips."""
        def make():
            if style != NEUTRAL:
                self.check_style(style)
                return self.style_models[style].posteriors.get(primitive)
            p = self.primitives[primitive]
            y = np.asarray(self.convae().encode(np.ascontiguousarray(p.clips, dtype=np.float32)))
            mu, logvar = self.vae(primitive).encode(y.reshape(y.shape[0], -1))
            return np.concatenate([mu, logvar], axis=1).astype(np.float32)
        return self.derived(("posterior", primitive, style), make)

    def residual(self, primitive: str, style: str = NEUTRAL) -> Optional[np.ndarray]:
        """(window, 66) correction added to the primitive's decoded steps in this style:
        the mean of (real instance - its autoencoder reconstruction) over the style's
        example instances (stored with the style) or, for neutral, over the training
        clips (computed once); None where the library holds none."""
        def make():
            if style != NEUTRAL:
                self.check_style(style)
                res = self.style_models[style].residuals.get(primitive)
                if res is None and self.style_models[style].residuals:
                    res = self.residual(primitive, NEUTRAL)
            else:
                clips = np.ascontiguousarray(self.primitives[primitive].clips, dtype=np.float32)
                rec = np.asarray(self.convae().reconstruct(clips), dtype=np.float32)
                res = (self.denormalise(clips) - self.denormalise(rec)).mean(axis=0)
            return None if res is None else np.asarray(res, dtype=np.float32)
        return self.derived(("residual", primitive, style), make)

    def pool_durations(self, primitive: str, style: str = NEUTRAL) -> Optional[np.ndarray]:
        """Seconds of each step of the posterior pool (``posterior``) in this style, or None
        where the library does not hold them (then the training clips' durations shifted
        by the style's timing are used)."""
        if style == NEUTRAL:
            return np.asarray(self.primitives[primitive].durations, dtype=np.float64)
        self.check_style(style)
        d = self.style_models[style].pool_durations.get(primitive)
        return None if d is None else np.asarray(d, dtype=np.float64)

    def duration_model(self, primitive: str, style: str = NEUTRAL) -> DurationModel:
        if style != NEUTRAL and primitive in self.style_models[style].durations:
            return self.style_models[style].durations[primitive]
        return self.primitives[primitive].duration

    def normalise(self, x: np.ndarray) -> np.ndarray:
        return ((x - self.norm_mean) / self.norm_std).astype(np.float32)

    def denormalise(self, x: np.ndarray) -> np.ndarray:
        return (x * self.norm_std + self.norm_mean).astype(np.float32)

    def set_style(self, style: StyleModel) -> None:
        """Add or replace a style (drops cached models of that style)."""
        if style.name == NEUTRAL:
            raise ValueError("'neutral' is the library's own style and cannot be replaced")
        self.lean_style(style)
        self.style_models[style.name] = style
        self._derived = {k: v for k, v in self._derived.items() if k[-1] != style.name}

    def lean_style(self, style: StyleModel) -> StyleModel:
        """Turn a style's whole decoders into what the file keeps and sampling reads
        (``MotionDecoder``s with weights rounded as ``self.weights`` stores them), in
        place, so a style samples the same before and after a save and load."""
        compose = composing_pays(self.vae_config, self.convae_config)
        for prim, dec in list(style.decoders.items()):
            if compose:
                md = MotionDecoder.compose(self.vae_config, dec, self.convae())
                style.motion[prim] = MotionDecoder(md.sizes, _round_weights(md.hidden, self.weights),
                                                   _round_weights(md.motion, self.weights))
                del style.decoders[prim]
            else:
                style.decoders[prim] = _round_weights(dec, self.weights)
        self._derived = {k: v for k, v in self._derived.items() if k[-1] != style.name}
        return style

    def sizes(self) -> Optional[dict]:
        """Bytes in the file per part, as read (None for a library not read from a
        file): {"neutral": {"autoencoder", "vae", "clips", "other", "total"},
        "styles": {name: bytes}, "total", "file", "dtypes": {dtype: bytes}}."""
        if not self.stored:
            return None
        neutral = {"autoencoder": 0, "vae": 0, "clips": 0, "other": 0}
        styles: Dict[str, int] = {}
        dtypes: Dict[str, int] = {}
        for name, (dtype, nbytes) in self.stored.items():
            part, item = _part_of(name)
            if part == "style":
                styles[item] = styles.get(item, 0) + nbytes
            else:
                neutral[item] += nbytes
            dtypes[dtype] = dtypes.get(dtype, 0) + nbytes
        neutral["total"] = sum(neutral.values())
        return {"neutral": neutral, "styles": dict(sorted(styles.items())),
                "total": neutral["total"] + sum(styles.values()), "file": self.file_size,
                "dtypes": dtypes}

    # -- info --------------------------------------------------------------------------
    def info(self) -> dict:
        """A JSON-friendly summary: styles, actions, primitives, sizes, settings."""
        prims = {}
        for name, p in sorted(self.primitives.items()):
            prims[name] = {"instances": int(len(p.durations)),
                           "duration_mean_s": float(np.exp(p.duration.mean)),
                           "duration_min_s": float(p.durations.min()) if len(p.durations) else 0.0,
                           "duration_max_s": float(p.durations.max()) if len(p.durations) else 0.0}
        styles = {NEUTRAL: {"examples": [], "primitives": sorted(self.primitives),
                            "smoothing": self.smoothing.get(NEUTRAL)}}
        for name, s in sorted(self.style_models.items()):
            styles[name] = {"examples": list(s.examples), "alpha": s.alpha, "epochs": s.epochs,
                            "targets": dict(s.target_source), "seconds": round(s.seconds, 2),
                            "smoothing": self.smoothing.get(name)}
        return {"path": self.path, "format": FORMAT, "version": self.version,
                "weights": self.weights, "sizes": self.sizes(),
                "styles": self.styles, "actions": self.actions,
                "graphs": {a: g.to_dict() for a, g in self.graphs.items()},
                "primitives": prims, "style_details": styles,
                "convae": dict(self.convae_config), "vae": dict(self.vae_config),
                "frame_time": self.frame_time, "joints": list(self.skeleton.joint_names),
                "training_files": len(self.training_files), "timings": dict(self.timings),
                "settings": dict(self.settings)}

    # -- files -------------------------------------------------------------------------
    def save(self, path, weights: Optional[str] = None) -> None:
        """Write the library atomically (the previous file stays intact on failure), its
        weights stored as ``weights`` (default ``self.weights``, which it then becomes);
        styles are written as their lean decoders (``lean_style``)."""
        weights = self.weights if weights is None else weights
        if weights not in WEIGHT_DTYPES:
            raise ValueError(f"weights must be one of {WEIGHT_DTYPES}, got {weights!r}")
        self.weights = weights
        wt = lambda x: _stored_weights(x, weights)  # noqa: E731
        tensors = {"convae/params": wt(self.convae_params), "norm/mean": self.norm_mean,
                   "norm/std": self.norm_std, "skeleton/offsets": self.skeleton.offsets,
                   "skeleton/parents": np.asarray(self.skeleton.parents, dtype=np.int32)}
        prim_meta = {}
        for name, p in self.primitives.items():
            tensors[f"vae/{name}/params"] = wt(p.params)
            tensors[f"clips/{name}"] = wt(p.clips)
            tensors[f"durations/{name}"] = np.asarray(p.durations, dtype=np.float32)
            prim_meta[name] = {"duration": p.duration.to_dict(),
                               "history": [float(x) for x in p.history[-400:]]}
        style_meta = {}
        n_dec = vae_decoder_size(self.vae_config)
        for sname, s in self.style_models.items():
            motion = dict(s.motion)
            compose = composing_pays(self.vae_config, self.convae_config)
            for prim, dec in s.decoders.items():   # e.g. a style read from a version 2 file
                if compose:
                    motion[prim] = MotionDecoder.compose(self.vae_config, dec, self.convae())
                else:   # small networks: the whole decoder is smaller than the motion map
                    tensors[f"cvae/{sname}/{prim}/decoder"] = wt(np.asarray(dec).reshape(-1)[-n_dec:])
            for prim, md in motion.items():
                # sampling needs only the decoder, composed with the conv decoder; the
                # encoder of a CVAE is the neutral one's
                tensors[f"cvae/{sname}/{prim}/hidden"] = wt(md.hidden)
                tensors[f"cvae/{sname}/{prim}/motion"] = wt(md.motion)
            for prim, post in s.posteriors.items():
                tensors[f"cvae/{sname}/{prim}/posterior"] = np.asarray(post, dtype=np.float32)
            for prim, d in s.pool_durations.items():
                tensors[f"cvae/{sname}/{prim}/pool_durations"] = np.asarray(d, dtype=np.float32)
            for prim, r in s.residuals.items():
                tensors[f"cvae/{sname}/{prim}/residual"] = np.asarray(r, dtype=np.float32)
            for prim, v in s.variations.items():
                tensors[f"cvae/{sname}/{prim}/variation"] = wt(v)
            style_meta[sname] = {"examples": list(s.examples), "alpha": float(s.alpha),
                                 "epochs": int(s.epochs), "seconds": float(s.seconds),
                                 "primitives": sorted(set(s.decoders) | set(s.motion)),
                                 "durations": {k: v.to_dict() for k, v in s.durations.items()},
                                 "target_source": dict(s.target_source),
                                 "history": {k: [float(x) for x in v[-400:]]
                                             for k, v in s.history.items()}}
        meta = {"format": FORMAT, "version": FORMAT_VERSION, "created": time.time(),
                "weights": weights,
                "convae": self.convae_config, "vae": self.vae_config,
                "primitives": prim_meta, "styles": style_meta,
                "graphs": {a: g.to_dict() for a, g in self.graphs.items()},
                "skeleton": {"joint_names": list(self.skeleton.joint_names)},
                "frame_time": self.frame_time, "settings": self.settings,
                "training_files": self.training_files, "timings": self.timings,
                "smoothing": {k: float(v) for k, v in self.smoothing.items()}}
        store.save(os.fspath(path), tensors, meta)
        self.path = os.fspath(path)
        self.version = FORMAT_VERSION

    @classmethod
    def load(cls, path) -> "Library":
        """Read and validate a library file (ModelError / OSError with the file name)."""
        path = os.fspath(path)
        if not os.path.exists(path):
            raise FileNotFoundError(f"style library '{path}' does not exist")
        stored: Dict[str, Tuple[str, int]] = {}
        tensors, meta = store.load(path, stored=stored)

        def need(name):
            if name not in tensors:
                raise ModelError(f"'{path}': not a complete style library (missing tensor '{name}')")
            return tensors[name]

        if meta.get("format") != FORMAT:
            raise ModelError(f"'{path}': not a LocoStyle style library (format "
                             f"{meta.get('format')!r}, expected {FORMAT!r})")
        version = meta.get("version")
        if version not in READ_VERSIONS:
            raise ModelError(f"'{path}': library format version {version}, this "
                             f"LocoStyle reads versions {READ_VERSIONS[0]} to {READ_VERSIONS[-1]}")
        weights = meta.get("weights", "fp32")
        if weights not in WEIGHT_DTYPES:
            raise ModelError(f"'{path}': malformed style library metadata (weights {weights!r}, "
                             f"expected one of {', '.join(WEIGHT_DTYPES)})")
        def typed(value, kind, what):
            """value when it is a kind (a JSON object / list / string), else ModelError."""
            if not isinstance(value, kind):
                names = {dict: "an object", list: "a list", str: "a string"}
                raise ModelError(f"'{path}': malformed style library metadata ({what} is "
                                 f"{type(value).__name__} {value!r:.40}, expected {names[kind]})")
            return value

        for key, kind in (("settings", dict), ("timings", dict), ("training_files", list)):
            if key in meta:
                typed(meta[key], kind, f"'{key}'")
        for i, f in enumerate(meta.get("training_files", [])):
            typed(f, str, f"training_files[{i}]")
        try:
            prims = {}
            for name, pm in meta["primitives"].items():
                prims[name] = PrimitiveModel(
                    name=name, params=need(f"vae/{name}/params"), clips=need(f"clips/{name}"),
                    durations=need(f"durations/{name}"),
                    duration=DurationModel.from_dict(pm["duration"]),
                    history=[float(h) for h in typed(pm.get("history", []), list,
                                                     f"primitive '{name}' history")])
            styles = {}
            n_dec = vae_decoder_size(meta["vae"])

            dec_sizes = [int(meta["vae"]["latent"])] + [int(h) for h in reversed(meta["vae"]["hidden"])]
            n_hidden = sum(a * b + b for a, b in zip(dec_sizes[:-1], dec_sizes[1:]))
            motion_shape = (dec_sizes[-1] + 1, int(meta["convae"]["window"]) * int(meta["convae"]["channels"]))

            def style_motion(sname, prim_names):
                """The lean decoders of a version 3 style, checked."""
                out = {}
                for prim in prim_names:
                    hid = tensors.get(f"cvae/{sname}/{prim}/hidden")
                    mot = tensors.get(f"cvae/{sname}/{prim}/motion")
                    if hid is None and mot is None and f"cvae/{sname}/{prim}/decoder" in tensors:
                        continue   # a whole decoder (version 2, or small networks)
                    if prim not in prims:
                        raise ModelError(f"'{path}': style '{sname}' has a model for unknown "
                                         f"primitive '{prim}'")
                    for what, t, shape in (("hidden", hid, (n_hidden,)), ("motion", mot, motion_shape)):
                        if t is None:
                            raise ModelError(f"'{path}': not a complete style library (missing "
                                             f"tensor 'cvae/{sname}/{prim}/{what}')")
                        if t.dtype != np.float32 or tuple(t.reshape(-1).shape if what == "hidden"
                                                          else t.shape) != shape:
                            raise ModelError(f"'{path}': style '{sname}', primitive '{prim}': "
                                             f"{what} tensor of shape {t.shape}, expected {shape}")
                        if not np.isfinite(t).all():
                            raise ModelError(f"'{path}': style '{sname}', primitive '{prim}': "
                                             f"{what} tensor contains NaN or infinite values")
                    out[prim] = MotionDecoder(dec_sizes, hid.reshape(-1), mot)
                return out

            def style_decoder(sname, prim):
                dec = need(f"cvae/{sname}/{prim}/decoder")
                if prim not in prims:
                    raise ModelError(f"'{path}': style '{sname}' has a model for unknown primitive "
                                     f"'{prim}'")
                if dec.size != n_dec or prims[prim].params.size < n_dec:
                    raise ModelError(f"'{path}': style '{sname}', primitive '{prim}': decoder of "
                                     f"{dec.size} parameters, expected {n_dec}")
                return dec.reshape(-1)

            lat = int(meta["vae"]["latent"])
            win_shape = (int(meta["convae"]["window"]), int(meta["convae"]["channels"]))

            def style_tensors(sname, prim_names, what, valid, expected):
                """{prim: tensor} of a style's optional per-primitive tensors 'what'
                (float32), each checked by valid(prim, t); ModelError naming it."""
                out = {}
                for prim in prim_names:
                    t = tensors.get(f"cvae/{sname}/{prim}/{what}")
                    if t is None:
                        continue
                    t = np.asarray(t, dtype=np.float32)
                    if not valid(prim, t):
                        raise ModelError(f"'{path}': style '{sname}', primitive '{prim}': "
                                         f"{what} tensor of shape {t.shape}, expected "
                                         f"{expected(prim)}")
                    out[prim] = t.reshape(-1) if what == "pool_durations" else t
                return out

            def style_posteriors(sname, prim_names):
                return style_tensors(
                    sname, prim_names, "posterior",
                    lambda _, t: t.ndim == 2 and t.shape[1] == 2 * lat and np.isfinite(t).all(),
                    lambda _: f"(n, {2 * lat}) finite values")

            def style_residuals(sname, prim_names):
                return style_tensors(
                    sname, prim_names, "residual",
                    lambda _, t: t.shape == win_shape and np.isfinite(t).all(),
                    lambda _: f"{win_shape} finite values")

            def style_variations(sname, prim_names):
                return style_tensors(
                    sname, prim_names, "variation",
                    lambda _, t: t.ndim == 3 and t.shape[1:] == win_shape and len(t) > 0
                    and np.isfinite(t).all(),
                    lambda _: f"(n, {win_shape[0]}, {win_shape[1]}) finite values")

            def pool_durations(sname, prim_names):
                def n_post(prim):
                    post = tensors.get(f"cvae/{sname}/{prim}/posterior")
                    return -1 if post is None else len(post)
                return style_tensors(
                    sname, prim_names, "pool_durations",
                    lambda prim, t: t.size == n_post(prim) and bool((t > 0).all()),
                    lambda prim: f"({n_post(prim)},) positive seconds, one per posterior")

            for sname, sm in meta["styles"].items():
                styles[sname] = StyleModel(
                    name=sname, examples=[typed(e, str, f"style '{sname}' example")
                                          for e in typed(sm["examples"], list,
                                                         f"style '{sname}' examples")],
                    alpha=float(sm["alpha"]),
                    epochs=int(sm["epochs"]),
                    decoders={p: style_decoder(sname, p) for p in sm["primitives"]
                              if f"cvae/{sname}/{p}/hidden" not in tensors
                              and f"cvae/{sname}/{p}/motion" not in tensors},
                    motion=style_motion(sname, sm["primitives"]),
                    durations={k: DurationModel.from_dict(v) for k, v in sm["durations"].items()},
                    target_source=dict(typed(sm.get("target_source", {}), dict,
                                             f"style '{sname}' target_source")),
                    seconds=float(sm.get("seconds", 0.0)),
                    posteriors=style_posteriors(sname, sm["primitives"]),
                    pool_durations=pool_durations(sname, sm["primitives"]),
                    residuals=style_residuals(sname, sm["primitives"]),
                    variations=style_variations(sname, sm["primitives"]),
                    history={k: [float(x) for x in typed(v, list, f"style '{sname}' history")]
                             for k, v in typed(sm.get("history", {}), dict,
                                               f"style '{sname}' history").items()})
            def smoothing_of(m):
                out = {}
                for k, v in typed(m.get("smoothing", {}), dict, "'smoothing'").items():
                    if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= 10:
                        raise ModelError(f"'{path}': malformed style library metadata "
                                         f"(smoothing of '{k}' is {v!r}, expected 0..10 frames)")
                    out[str(k)] = float(v)
                return out

            graphs = {a: MotionGraph.from_dict(g) for a, g in meta["graphs"].items()}
            skel = Skeleton(list(meta["skeleton"]["joint_names"]),
                            np.asarray(need("skeleton/parents"), dtype=np.int32),
                            np.asarray(need("skeleton/offsets"), dtype=np.float32))
            lib = cls(convae_config=meta["convae"], convae_params=need("convae/params"),
                      norm_mean=need("norm/mean"), norm_std=need("norm/std"),
                      vae_config=meta["vae"], primitives=prims, graphs=graphs, skeleton=skel,
                      frame_time=float(meta["frame_time"]), settings=meta.get("settings", {}),
                      styles=styles, training_files=meta.get("training_files", []),
                      timings=meta.get("timings", {}), smoothing=smoothing_of(meta),
                      weights=weights)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            if isinstance(exc, ModelError):
                raise
            raise ModelError(f"'{path}': malformed style library metadata ({exc!r})") from None
        if skel.offsets.shape != (len(skel.joint_names), 3) or len(skel.parents) != len(skel.joint_names):
            raise ModelError(f"'{path}': skeleton arrays do not match its {len(skel.joint_names)} joints")
        channels = lib.convae_config.get("channels", 0)
        if not isinstance(channels, int) or isinstance(channels, bool):
            raise ModelError(f"'{path}': malformed style library metadata (convae channels "
                             f"{channels!r}, expected an integer)")
        if lib.norm_mean.shape != (channels,) or lib.norm_std.shape != (channels,):
            raise ModelError(f"'{path}': normalisation statistics have shape {lib.norm_mean.shape}, "
                             f"expected ({channels},)")
        lib.path = path
        lib.version = version
        lib.stored = stored
        lib.file_size = os.path.getsize(path)
        return lib


def composing_pays(vae_config: dict, convae_config: dict) -> bool:
    """Whether a style's decoder is kept as a ``MotionDecoder``: when the motion map
    (window x channels per hidden unit) is smaller than the output layer it replaces
    (input_dim per hidden unit); the paper's sizes: 3,960 < 7,680."""
    return int(convae_config["window"]) * int(convae_config["channels"]) < int(vae_config["input_dim"])


def _set_params(model, params: np.ndarray, what: str) -> None:
    target = model.params
    if target.size != params.size:
        raise ModelError(f"{what}: the library holds {params.size} parameters, the model "
                         f"expects {target.size} (incompatible sizes)")
    target[...] = np.asarray(params, dtype=np.float32).reshape(target.shape)


def vae_decoder_size(vae_config: dict) -> int:
    """Parameters of a VAE's decoder: latent -> reversed(hidden) -> input_dim, weights and
    biases; they are the tail of the flat parameter buffer (ls_nn.h layout: encoder
    layers, mean, log-variance, then decoder layers)."""
    sizes = [int(vae_config["latent"])] + [int(h) for h in reversed(vae_config["hidden"])] + \
        [int(vae_config["input_dim"])]
    return int(sum(a * b + b for a, b in zip(sizes[:-1], sizes[1:])))


def _check_size(what: str, at_least: int, params: Optional[np.ndarray]) -> None:
    """Refuse sizes that need more parameters than the library holds before building the
    model (a small crafted file must not make a Blender session allocate gigabytes)."""
    if params is not None and at_least > np.asarray(params).size:
        raise ModelError(f"{what}: the library's sizes need at least {at_least} parameters but it "
                         f"holds {np.asarray(params).size} (the model is not built)")


def make_vae(vae_config: dict, params: Optional[np.ndarray] = None, seed: int = 0):
    """A VAE of the library's sizes, with the given parameters when not None."""
    from . import nn
    _check_size("vae", 2 * vae_config["input_dim"] * vae_config["hidden"][0], params)
    m = nn.VAE(input_dim=vae_config["input_dim"], hidden=tuple(vae_config["hidden"]),
               latent=vae_config["latent"], seed=seed)
    if params is not None:
        _set_params(m, params, "vae")
    return m


def display_name(primitive: str) -> str:
    """'walk_leftStance' -> 'leftStance' (for messages)."""
    return short_name(primitive)


def default_skeleton(offsets: np.ndarray) -> Skeleton:
    return Skeleton(list(sk.CANONICAL_JOINTS), sk.CANONICAL_PARENTS.copy(),
                    np.asarray(offsets, dtype=np.float32))
