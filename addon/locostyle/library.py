"""The style library: ONE file with everything needed to generate motion.

Contents (a ``locostyle.store`` file, saved atomically):

* the convolutional autoencoder (``convae/params``) and the per-channel normalisation
  statistics (``norm/mean``, ``norm/std``);
* per primitive (e.g. ``walk_leftStance``): the neutral VAE (``vae/<p>/params``), its
  normalised training clips (``clips/<p>``, (n, 60, 66), kept so styles can be added
  later without the original files) and its real durations (``durations/<p>``, seconds);
* per style and primitive: the CVAE's decoder (``cvae/<style>/<p>/decoder``; sampling
  needs only the decoder, and the paper's VAE is 8.2 M parameters, half of them in the
  encoder) and the style's duration model; the style's example file names and how each primitive's target was
  obtained (own instances or the whole-example fallback) live in the metadata;
* the motion graph of every action, the skeleton (canonical joint names, parents and
  T-pose offsets in metres) and the training settings.

``Library.load`` validates the file (``locostyle.ModelError`` names the file and what
is wrong); models are built lazily and cached.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

from . import skeleton as sk
from . import store
from ._native import ModelError
from .graph import MotionGraph, short_name

FORMAT = "locostyle-library"
FORMAT_VERSION = 2
NEUTRAL = "neutral"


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


class Library:
    """A trained style library (see the module doc)."""

    def __init__(self, *, convae_config: dict, convae_params: np.ndarray, norm_mean: np.ndarray,
                 norm_std: np.ndarray, vae_config: dict, primitives: Dict[str, PrimitiveModel],
                 graphs: Dict[str, MotionGraph], skeleton: Skeleton, frame_time: float,
                 settings: dict, styles: Optional[Dict[str, StyleModel]] = None,
                 training_files: Optional[List[str]] = None, timings: Optional[dict] = None,
                 smoothing: Optional[Dict[str, float]] = None):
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
        self.path: Optional[str] = None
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
                if primitive not in decoders:
                    raise ValueError(f"style '{style}' has no model for primitive '{primitive}'")
                params = np.array(params, dtype=np.float32, copy=True)
                n_dec = vae_decoder_size(self.vae_config)
                params[-n_dec:] = np.asarray(decoders[primitive]).reshape(-1)[-n_dec:]
            return make_vae(self.vae_config, params)
        return self.derived((primitive, style), make)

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
        self.style_models[style.name] = style
        self._derived = {k: v for k, v in self._derived.items() if k[-1] != style.name}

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
        return {"path": self.path, "format": FORMAT, "version": FORMAT_VERSION,
                "styles": self.styles, "actions": self.actions,
                "graphs": {a: g.to_dict() for a, g in self.graphs.items()},
                "primitives": prims, "style_details": styles,
                "convae": dict(self.convae_config), "vae": dict(self.vae_config),
                "frame_time": self.frame_time, "joints": list(self.skeleton.joint_names),
                "training_files": len(self.training_files), "timings": dict(self.timings),
                "settings": dict(self.settings)}

    # -- files -------------------------------------------------------------------------
    def save(self, path) -> None:
        """Write the library atomically (the previous file stays intact on failure)."""
        tensors = {"convae/params": self.convae_params, "norm/mean": self.norm_mean,
                   "norm/std": self.norm_std, "skeleton/offsets": self.skeleton.offsets,
                   "skeleton/parents": np.asarray(self.skeleton.parents, dtype=np.int32)}
        prim_meta = {}
        for name, p in self.primitives.items():
            tensors[f"vae/{name}/params"] = p.params
            tensors[f"clips/{name}"] = p.clips
            tensors[f"durations/{name}"] = np.asarray(p.durations, dtype=np.float32)
            prim_meta[name] = {"duration": p.duration.to_dict(),
                               "history": [float(x) for x in p.history[-400:]]}
        style_meta = {}
        n_dec = vae_decoder_size(self.vae_config)
        for sname, s in self.style_models.items():
            for prim, dec in s.decoders.items():
                # sampling needs only the decoder (the parameters' tail); the encoder of a
                # CVAE is the neutral one's
                tensors[f"cvae/{sname}/{prim}/decoder"] = np.asarray(dec).reshape(-1)[-n_dec:]
            for prim, post in s.posteriors.items():
                tensors[f"cvae/{sname}/{prim}/posterior"] = np.asarray(post, dtype=np.float32)
            for prim, d in s.pool_durations.items():
                tensors[f"cvae/{sname}/{prim}/pool_durations"] = np.asarray(d, dtype=np.float32)
            for prim, r in s.residuals.items():
                tensors[f"cvae/{sname}/{prim}/residual"] = np.asarray(r, dtype=np.float32)
            for prim, v in s.variations.items():
                tensors[f"cvae/{sname}/{prim}/variation"] = np.asarray(v, dtype=np.float32)
            style_meta[sname] = {"examples": list(s.examples), "alpha": float(s.alpha),
                                 "epochs": int(s.epochs), "seconds": float(s.seconds),
                                 "primitives": sorted(s.decoders),
                                 "durations": {k: v.to_dict() for k, v in s.durations.items()},
                                 "target_source": dict(s.target_source),
                                 "history": {k: [float(x) for x in v[-400:]]
                                             for k, v in s.history.items()}}
        meta = {"format": FORMAT, "version": FORMAT_VERSION, "created": time.time(),
                "convae": self.convae_config, "vae": self.vae_config,
                "primitives": prim_meta, "styles": style_meta,
                "graphs": {a: g.to_dict() for a, g in self.graphs.items()},
                "skeleton": {"joint_names": list(self.skeleton.joint_names)},
                "frame_time": self.frame_time, "settings": self.settings,
                "training_files": self.training_files, "timings": self.timings,
                "smoothing": {k: float(v) for k, v in self.smoothing.items()}}
        store.save(os.fspath(path), tensors, meta)
        self.path = os.fspath(path)

    @classmethod
    def load(cls, path) -> "Library":
        """Read and validate a library file (ModelError / OSError with the file name)."""
        path = os.fspath(path)
        if not os.path.exists(path):
            raise FileNotFoundError(f"style library '{path}' does not exist")
        tensors, meta = store.load(path)

        def need(name):
            if name not in tensors:
                raise ModelError(f"'{path}': not a complete style library (missing tensor '{name}')")
            return tensors[name]

        if meta.get("format") != FORMAT:
            raise ModelError(f"'{path}': not a LocoStyle style library (format "
                             f"{meta.get('format')!r}, expected {FORMAT!r})")
        if meta.get("version") != FORMAT_VERSION:
            raise ModelError(f"'{path}': library format version {meta.get('version')}, this "
                             f"LocoStyle reads version {FORMAT_VERSION}")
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
                    decoders={p: style_decoder(sname, p) for p in sm["primitives"]},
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
                      timings=meta.get("timings", {}), smoothing=smoothing_of(meta))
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
        return lib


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
