"""Training a style library: the neutral library from BVH files, then styles from examples.

``train_library(files, out_path, action, style_filter, settings, progress)``:
load + map every file (``locostyle.dataset``) -> 66-number frames (``features``) ->
normalisation statistics -> 60-frame windows (30 overlap) -> conv autoencoder ->
segmentation into primitives (``segmentation``) -> each instance resampled to the
window length and encoded -> one VAE per primitive, a log-normal duration model per
primitive, the motion graph from the observed primitive sequences, the skeleton's T-pose
offsets -> one library file (saved atomically at the end).

``add_style(library_path, name, example_files, alpha, epochs, settings, progress)``:
segment the example(s); each primitive's CVAE is warm-started from the neutral VAE and
trained on the neutral clips with the style loss towards the Gram matrix of the same
primitive's instances in the example (falling back to all windows of the example where
the primitive does not occur); the style's step timing comes from the same instances.
Only the style's models are trained; the file is rewritten atomically.

Progress: ``progress(stage, fraction, message) -> bool``; ``fraction`` is the overall
fraction done, ``message`` names the stage with its own progress and an ETA. Returning
True, or a KeyboardInterrupt (Ctrl-C) while training, raises ``locostyle.Cancelled``
and leaves the file on disk as it was.
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import dataset, features, windows
from .normalization import Normalizer
from . import skeleton as sk
from ._native import Cancelled
from .graph import MotionGraph
from .library import (NEUTRAL, DurationModel, Library, PrimitiveModel, StyleModel,
                      default_skeleton, make_vae, vae_decoder_size)

ProgressFn = Callable[[str, float, str], Optional[bool]]


@dataclass
class TrainSettings:
    """Every size and schedule of a library. The defaults are the paper's network sizes
    (Du et al. 2019: ConvAE 256 filters, kernel 25, windows of 60 frames with 30 overlap;
    VAE 512-256-128 -> 32; alpha 200) with the schedule and the departures that measured
    best with ../shared/eval on held-out real walks (docs/quality.md, bench/RESULTS.md):
    the autoencoder trained on the windows AND the resampled steps, with augmented copies
    (locostyle.augment), dropout 0.1, 150 epochs at lr 5e-4 of which the last 40 at a
    fifth of it; VAEs 150 epochs at lr 5e-4; the style loss on the batch's mean Gram;
    primitives with fewer than 4 instances left out; each style's smoothing calibrated to
    the jerk of its real motion. ``paper()`` is the paper's own schedule."""
    window: int = 60
    hop: int = 30
    filters: int = 256
    kernel: int = 25
    dropout: float = 0.1
    epochs_ae: int = 150
    batch_ae: int = 32
    lr_ae: float = 5e-4
    l1_ae: float = 0.0
    hidden: Tuple[int, ...] = (512, 256, 128)
    latent: int = 32
    epochs_vae: int = 150
    batch_vae: int = 32
    lr_vae: float = 5e-4
    alpha: float = 200.0
    epochs_style: int = 25
    lr_style: float = 2e-4
    prior_samples: int = 16
    #: a primitive with fewer instances (mirrored twins included) is left out of the
    #: library and its graph: the shared capture holds one start from standing and one
    #: stop in 76 normal walks, and a model of one clip replays it (a stop that turned
    #: 147 degrees ended every walk); walks then begin and end on steady steps
    min_instances: int = 4
    #: train the autoencoder on the resampled primitive instances too (not only windows)
    ae_steps: bool = True
    #: the Gram style loss on "sample" (every decoded sample's Gram, the paper) or
    #: "batch" (the batch's mean Gram: the style as a distribution)
    style_loss: str = "batch"
    #: share of the CVAE's content data made of the style example's own instances
    #: (repeated; 0: the neutral clips only, as in the paper)
    style_example_share: float = 0.0
    #: the latent pool a style samples from: "neutral" (its posteriors of the neutral
    #: clips), "example" (of the example's instances) or "both"
    style_pool: str = "neutral"
    #: augmented copies (locostyle.augment) added to the autoencoder's data, as a
    #: fraction of it (0: none)
    ae_augment: float = 1.0
    #: choose each style's smoothing to match the jerk of its real motion
    #: (locostyle.calibration); off: synthesis.SMOOTH_SIGMA for every style
    calibrate_smoothing: bool = True
    #: the autoencoder's last epochs at a fifth of lr_ae (0: none)
    epochs_ae_anneal: int = 40
    mirror_below: int = 20
    threads: int = 1
    seed: int = 0
    #: the (C)VAEs' products: "auto" (bf16 where the CPU has AVX512-BF16 and threads == 1),
    #: "fp32" or "bf16"; see locostyle.nn.VAE.train
    precision: str = "auto"
    #: how the library file stores its weights: "fp16" (default), "bf16" or "fp32"
    #: (locostyle.library.Library.weights)
    weights: str = "fp16"

    @classmethod
    def paper(cls, **overrides) -> "TrainSettings":
        """The paper's own schedule (Du et al. 2019): ConvAE 300 epochs at lr 1e-5, VAE 300
        epochs at lr 1e-4, alpha 200 (hours here, and under-trained on small data)."""
        base = cls(dropout=0.25, epochs_ae=300, batch_ae=32, lr_ae=1e-5, epochs_vae=300,
                   lr_vae=1e-4, alpha=200.0, epochs_style=40, lr_style=1e-4, prior_samples=16,
                   ae_steps=False, ae_augment=0.0, epochs_ae_anneal=0, style_loss="sample",
                   min_instances=1, calibrate_smoothing=False)
        return replace(base, **overrides)

    @classmethod
    def tiny(cls, **overrides) -> "TrainSettings":
        """Small sizes that train a usable-but-rough library in seconds (tests)."""
        base = cls(filters=16, kernel=5, epochs_ae=4, batch_ae=16, lr_ae=1e-3, hidden=(32, 16),
                   latent=4, epochs_vae=8, batch_vae=16, lr_vae=1e-3, epochs_style=3,
                   lr_style=1e-3, alpha=1.0, min_instances=1)
        return replace(base, **overrides)

    @classmethod
    def fast(cls, **overrides) -> "TrainSettings":
        """The paper's network sizes with a schedule for this machine (bench/acceptance):
        higher learning rates and fewer epochs."""
        base = cls(epochs_ae=60, epochs_ae_anneal=15, batch_ae=32, lr_ae=5e-4, l1_ae=0.0,
                   epochs_vae=100, lr_vae=5e-4, epochs_style=25, lr_style=2e-4)
        return replace(base, **overrides)

    @classmethod
    def small(cls, **overrides) -> "TrainSettings":
        """Smaller networks (64 filters, VAE 256-128 -> 16) that train a library on the
        bundled samples in a minute or two (the demo, demo.sh); libraries of ~70 MB."""
        base = cls(filters=64, kernel=25, hidden=(256, 128), latent=16, epochs_ae=120,
                   batch_ae=32, lr_ae=1e-3, epochs_vae=200, lr_vae=5e-4, epochs_style=40,
                   lr_style=3e-4)
        return replace(base, **overrides)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "TrainSettings":
        known = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        if "hidden" in known:
            known["hidden"] = tuple(known["hidden"])
        return cls(**known)


# ---------------------------------------------------------------------------------------
# progress


class Progress:
    """Maps stage-local progress onto one overall fraction with an ETA; cancels."""

    def __init__(self, callback: Optional[ProgressFn], weights: Dict[str, float]):
        self.callback = callback
        total = sum(weights.values()) or 1.0
        self.starts, acc = {}, 0.0
        self.weights = {}
        for k, w in weights.items():
            self.starts[k] = acc / total
            self.weights[k] = w / total
            acc += w
        self.t0 = time.perf_counter()
        self.stage_t0: Dict[str, float] = {}
        self.timings: Dict[str, float] = {}
        self.cancelled = False

    def begin(self, stage: str) -> None:
        self.stage_t0[stage] = time.perf_counter()
        self.report(stage, 0.0, "")

    def end(self, stage: str) -> None:
        self.timings[stage] = round(time.perf_counter() - self.stage_t0.get(stage, self.t0), 3)
        self.report(stage, 1.0, f"done in {self.timings[stage]:.1f} s")

    def report(self, stage: str, local: float, detail: str) -> None:
        key = stage if stage in self.starts else stage.split(":", 1)[0]
        overall = self.starts.get(key, 0.0) + self.weights.get(key, 0.0) * min(max(local, 0.0), 1.0)
        elapsed = time.perf_counter() - self.t0
        eta = elapsed * (1.0 - overall) / overall if overall > 1e-3 else float("nan")
        msg = f"{stage} {100 * local:5.1f}%"
        if detail:
            msg += f" {detail}"
        msg += f" | total {100 * overall:5.1f}% elapsed {fmt_seconds(elapsed)}"
        if math.isfinite(eta):
            msg += f" ETA {fmt_seconds(eta)}"
        if self.callback is not None:
            try:
                stop = self.callback(stage, overall, msg)
            except KeyboardInterrupt:
                stop = True
            if stop:
                self.cancelled = True
                raise Cancelled(f"cancelled during {stage}")

    def nn_callback(self, stage: str, epochs: int):
        """A locostyle.nn progress callback for one training stage; returns True to cancel
        (and remembers it) when the user's callback asks to stop or on Ctrl-C."""
        def cb(epoch, step, steps_per_epoch, losses):
            try:
                local = (epoch + (step / max(steps_per_epoch, 1))) / max(epochs, 1)
                loss = float(np.asarray(losses).reshape(-1)[0]) if losses is not None else float("nan")
                self.report(stage, local, f"epoch {min(epoch + 1, epochs)}/{epochs} loss {loss:.4g}")
            except Cancelled:
                return True
            except KeyboardInterrupt:
                self.cancelled = True
                return True
            return False
        return cb

    def check(self, stage: str) -> None:
        if self.cancelled:
            raise Cancelled(f"cancelled during {stage}")


def fmt_seconds(s: float) -> str:
    s = max(0.0, float(s))
    if s < 60:
        return f"{s:.0f}s"
    if s < 3600:
        return f"{int(s // 60)}m{int(s % 60):02d}s"
    return f"{int(s // 3600)}h{int(s % 3600 // 60):02d}m"


def _train_model(model, data, progress: Progress, stage: str, **kwargs):
    """model.train(...) with cancellation and Ctrl-C mapped onto Cancelled."""
    epochs = kwargs["epochs"]
    try:
        hist = model.train(data, progress=progress.nn_callback(stage, epochs), **kwargs)
    except KeyboardInterrupt:
        raise Cancelled(f"cancelled during {stage}") from None
    except Cancelled:
        raise Cancelled(f"cancelled during {stage}") from None
    progress.check(stage)
    return np.asarray(hist)


# ---------------------------------------------------------------------------------------
# data preparation


def resample(x: np.ndarray, n_out: int) -> np.ndarray:
    """Linear resampling of (n_in, C) frames to n_out frames over the same time span (C)."""
    return windows.resample(x, int(n_out))


def make_windows(feats: np.ndarray, window: int, hop: int) -> np.ndarray:
    """(n, window, C) windows of (F, C) frames (a clip shorter than a window is padded)."""
    return windows.make_windows(feats, window, hop, pad=True)


def norm_stats(frames: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Per-channel mean; one shared std for the 63 joint-position channels and one per
    velocity channel (``locostyle.normalization``, Holden et al. 2016)."""
    n = Normalizer.fit(frames)
    return n.mean, n.std


@dataclass
class LoadedMotion:
    path: str
    positions: np.ndarray
    frame_time: float
    features: np.ndarray
    primitives: list = field(default_factory=list)


def load_motion(path, frame_time: Optional[float] = None) -> LoadedMotion:
    """Canonical positions and features of one file (resampled to frame_time if given)."""
    pos, ft = dataset.load_canonical(path)
    if frame_time is not None and abs(ft - frame_time) > 1e-6 and pos.shape[0] > 1:
        n = int(round((pos.shape[0] - 1) * ft / frame_time)) + 1
        pos = resample(pos.reshape(pos.shape[0], -1), n).reshape(n, sk.N_JOINTS, 3)
        ft = frame_time
    return LoadedMotion(os.fspath(path), pos, ft, features.positions_to_features(pos, ft))


def segment_motion(m: LoadedMotion, action: str) -> list:
    from . import segmentation
    m.primitives = list(segmentation.segment(m.positions, m.frame_time, action=action))
    return m.primitives


def primitive_clips(m: LoadedMotion, window: int) -> List[Tuple[str, np.ndarray, float]]:
    """(name, (window, 66) resampled features, duration in seconds) per primitive of m."""
    out = []
    for p in m.primitives:
        start, end = int(p.start), int(p.end)
        if start < 0 or end >= m.features.shape[0] or end <= start:
            continue
        duration = (end - start) * m.frame_time
        # resample_clip keeps the clip's root path exactly (windows.resample drifts by mm)
        out.append((p.name, windows.resample_clip(m.features[start:end + 1], window,
                                                  m.frame_time), duration))
    return out


_MIRROR_PAIRS = [(sk.JOINT_INDEX[f"{n}_L"], sk.JOINT_INDEX[f"{n}_R"])
                 for n in ("Shoulder", "UpperArm", "LowerArm", "Hand", "UpperLeg", "LowerLeg",
                           "Foot", "Toes")]


def mirror_features(x: np.ndarray) -> np.ndarray:
    """The left/right mirror image of (..., 66) frames: left and right joints swapped, local
    x (sideways) negated, sideways and turning velocities negated."""
    y = np.array(x, dtype=np.float32, copy=True)
    pos = y[..., :63].reshape(y.shape[:-1] + (21, 3))
    src = pos.copy()
    for a, b in _MIRROR_PAIRS:
        pos[..., a, :], pos[..., b, :] = src[..., b, :], src[..., a, :]
    pos[..., 0] *= -1.0
    y[..., :63] = pos.reshape(y.shape[:-1] + (63,))
    y[..., features.VELOCITY_X] *= -1.0
    y[..., features.TURN_VELOCITY] *= -1.0
    return y


def mirror_name(name: str) -> str:
    """'walk_beginLeftStance' <-> 'walk_beginRightStance', 'walk_leftStance' <-> ..."""
    for a, b in (("Left", "Right"), ("left", "right")):
        if a in name:
            return name.replace(a, b)
        if b in name:
            return name.replace(b, a)
    return name


def encode_clips(convae, clips_norm: np.ndarray, threads: int = 1) -> np.ndarray:
    """(n, window, 66) normalised clips -> (n, window/2 * filters) VAE inputs."""
    y = np.asarray(convae.encode(np.ascontiguousarray(clips_norm, dtype=np.float32)))
    return np.ascontiguousarray(y.reshape(y.shape[0], -1), dtype=np.float32)


def collect_files(files: Sequence, action: Optional[str], style_filter: Optional[str]) -> List[str]:
    """BVH files from files/folders, filtered by action and style (mocap file naming);
    a clear error when nothing matches."""
    paths = [os.fspath(f) for f in files]
    for p in paths:
        if not os.path.exists(p):
            raise FileNotFoundError(f"training data '{p}' does not exist")
    found = dataset.find_files(paths, action=None)
    named = [f for f in found if dataset.parse_name(f)["content"]]
    if named:  # mocap naming: filter by action and style
        sel = dataset.find_files(paths, action=action or None, style=style_filter or None)
        sel += [f for f in found if not dataset.parse_name(f)["content"]]
    else:      # arbitrary names: take everything
        sel = found
    if not sel:
        raise ValueError(f"no BVH files for action '{action}' and style '{style_filter}' in "
                         f"{paths} ({len(found)} BVH files seen)")
    return sel


# ---------------------------------------------------------------------------------------
# training


def train_library(files: Sequence, out_path, action: str = "walk",
                  style_filter: Optional[str] = "normal", settings: Optional[TrainSettings] = None,
                  progress: Optional[ProgressFn] = None, motions: Optional[List[LoadedMotion]] = None
                  ) -> Library:
    """Train a neutral library from BVH files (or ready LoadedMotion objects) and save it
    to out_path atomically. Returns the Library."""
    from . import nn

    st = settings or TrainSettings()
    t_start = time.perf_counter()
    prog = Progress(progress, {"load": 1.0, "segment": 0.5, "autoencoder": 6.0, "vae": 6.0,
                               "save": 0.2})
    prog.begin("load")
    if motions is None:
        paths = collect_files(files, action, style_filter)
        motions = []
        ft0 = None
        for i, f in enumerate(paths):
            m = load_motion(f, ft0)
            ft0 = ft0 or m.frame_time
            motions.append(m)
            prog.report("load", (i + 1) / len(paths), os.path.basename(f))
    if not motions:
        raise ValueError("train_library: no motion to train on")
    frame_time = motions[0].frame_time
    prog.end("load")

    all_frames = np.concatenate([m.features for m in motions])
    mean, std = norm_stats(all_frames)
    windows = np.concatenate([make_windows((m.features - mean) / std, st.window, st.hop)
                              for m in motions]).astype(np.float32)

    prog.begin("segment")
    sequences, clips, durations = [], {}, {}
    failed = []
    for i, m in enumerate(motions):
        try:
            prims = segment_motion(m, action)
        except ValueError as exc:
            failed.append(f"{os.path.basename(m.path)}: {exc}")
            continue
        from . import segmentation
        sequences.extend(segmentation.sequences(prims))
        for name, clip, dur in primitive_clips(m, st.window):
            clips.setdefault(name, []).append(clip)
            durations.setdefault(name, []).append(dur)
        prog.report("segment", (i + 1) / len(motions), os.path.basename(m.path))
    # rare primitives (begin/end steps: most captures are cut mid-walk) also learn from the
    # mirror images of their opposite-foot counterparts; the graph counts mirrored sequences
    mirrored = {}
    if st.mirror_below > 0:
        for name in list(clips):
            twin = mirror_name(name)
            if twin != name and len(clips.get(twin, [])) < st.mirror_below:
                mirrored[twin] = ([mirror_features(c) for c in clips[name]], list(durations[name]))
        for twin, (cs, ds) in mirrored.items():
            clips.setdefault(twin, []).extend(cs)
            durations.setdefault(twin, []).extend(ds)
        sequences = sequences + [[mirror_name(n) for n in seq] for seq in sequences]
    usable = sorted(n for n, c in clips.items() if len(c) >= st.min_instances)
    if not usable:
        raise ValueError(f"segmentation found no primitive of action '{action}' with at least "
                         f"{st.min_instances} instances in {len(motions)} files"
                         + (f" (failures: {failed[:3]})" if failed else ""))
    graph = MotionGraph.from_sequences(action, [[n for n in s if n in usable] for s in sequences])
    prog.end("segment")

    # the autoencoder learns the representation it is used on: the real-time windows AND
    # every primitive instance as the VAEs and synthesis see it (resampled to the window
    # length, mirrored twins included); trained on windows alone it reconstructs the
    # stretched steps 3x worse and synthesis turns that error into jitter
    # (docs/quality.md, bench/RESULTS.md quality ladder)
    ae_data = windows
    if st.ae_steps:
        step_clips = [((np.stack(clips[n]) - mean) / std).astype(np.float32) for n in usable]
        ae_data = np.concatenate([windows] + step_clips).astype(np.float32)
    if st.ae_augment > 0:
        # plausible variations of the neutral clips (tempo, amplitude, lean, crouch,
        # mirror: locostyle.augment) so that the feature space also holds styled motion
        from .augment import augment_clips
        rng = np.random.default_rng(st.seed + 11)
        n_aug = int(round(st.ae_augment * len(ae_data)))
        pick = rng.integers(0, len(ae_data), size=n_aug)
        raw = ae_data[pick] * std + mean
        aug = (augment_clips(raw, rng) - mean) / std
        ae_data = np.concatenate([ae_data, aug.astype(np.float32)]).astype(np.float32)
    prog.begin("autoencoder")
    convae = nn.ConvAE(channels=features.N_CHANNELS, filters=st.filters, kernel=st.kernel,
                       window=st.window, dropout=st.dropout, seed=st.seed)
    # the last epochs_ae_anneal epochs run at a fifth of the learning rate (a second call:
    # the weights carry over, Adam's moments start afresh)
    n_anneal = min(max(int(st.epochs_ae_anneal), 0), st.epochs_ae - 1)
    l1 = {"l1": st.l1_ae} if st.l1_ae else {}
    sub = _SubProgress(prog, "autoencoder", 0.0, (st.epochs_ae - n_anneal) / st.epochs_ae, "")
    ae_hist = _train_model(convae, ae_data, sub, "autoencoder", epochs=st.epochs_ae - n_anneal,
                           batch_size=st.batch_ae, learning_rate=st.lr_ae, seed=st.seed,
                           threads=st.threads, **l1)
    if n_anneal > 0:
        sub = _SubProgress(prog, "autoencoder", 1.0 - n_anneal / st.epochs_ae,
                           n_anneal / st.epochs_ae, "annealing")
        ae_hist = np.concatenate([ae_hist, _train_model(
            convae, ae_data, sub, "autoencoder", epochs=n_anneal, batch_size=st.batch_ae,
            learning_rate=st.lr_ae * 0.2, seed=st.seed + 7, threads=st.threads, **l1)])
    prog.end("autoencoder")

    prog.begin("vae")
    vae_config = {"input_dim": (st.window // 2) * st.filters, "hidden": list(st.hidden),
                  "latent": st.latent}
    primitives: Dict[str, PrimitiveModel] = {}
    n_total = sum(len(clips[n]) for n in usable)
    done = 0
    for k, name in enumerate(usable):
        c = ((np.stack(clips[name]) - mean) / std).astype(np.float32)
        x = encode_clips(convae, c, st.threads)
        vae = make_vae(vae_config, seed=st.seed + 1 + k)
        sub = _SubProgress(prog, "vae", done / n_total, len(c) / n_total, name)
        hist = _train_model(vae, x, sub, f"vae:{name}", epochs=st.epochs_vae,
                            batch_size=st.batch_vae, learning_rate=st.lr_vae,
                            seed=st.seed + 1 + k, threads=st.threads, precision=st.precision)
        done += len(c)
        primitives[name] = PrimitiveModel(
            name=name, params=np.array(vae.params, dtype=np.float32, copy=True), clips=c,
            durations=np.asarray(durations[name], dtype=np.float32),
            duration=DurationModel.fit(durations[name]),
            history=[float(h) for h in np.asarray(hist).reshape(len(hist), -1)[:, 0]])
    prog.end("vae")

    prog.begin("save")
    from .pose import rest_offsets
    sample_pos = np.concatenate([m.positions[::10] for m in motions])
    lib = Library(
        convae_config={"channels": features.N_CHANNELS, "filters": st.filters,
                       "kernel": st.kernel, "window": st.window, "dropout": st.dropout},
        convae_params=np.array(convae.params, dtype=np.float32, copy=True),
        norm_mean=mean, norm_std=std, vae_config=vae_config, primitives=primitives,
        graphs={action: graph}, skeleton=default_skeleton(rest_offsets(sample_pos)),
        frame_time=frame_time, settings=st.to_dict(),
        training_files=[os.path.basename(m.path) for m in motions], weights=st.weights)
    lib._convae = convae
    if st.calibrate_smoothing:
        prog.timings["smoothing"] = _calibrate(lib, NEUTRAL, motions, action)
    lib.timings = dict(prog.timings)
    lib.timings["autoencoder_final_loss"] = float(np.asarray(ae_hist).reshape(-1)[-1]) if len(ae_hist) else float("nan")
    lib.timings["segmentation_failures"] = failed[:20]
    lib.timings["total"] = round(time.perf_counter() - t_start, 3)
    lib.save(out_path)
    try:
        prog.end("save")
    except Cancelled:
        pass  # the file is already written: a cancel now comes too late and is ignored
    return lib


def _calibrate(lib: Library, style: str, motions: List[LoadedMotion], action: str) -> dict:
    """Set lib.smoothing[style] to the width whose samples have the jerk of `motions`
    (locostyle.calibration); returns the target and the jerk measured per width."""
    from .calibration import calibrate_smoothing, pooled_jerk
    real_jerk = pooled_jerk([(m.positions, m.frame_time) for m in motions])
    lib.smoothing[style], measured = calibrate_smoothing(lib, style, real_jerk, action)
    return {"target_jerk": round(real_jerk, 1), **{str(k): round(v, 1) for k, v in measured.items()}}


class _SubProgress:
    """A Progress view for one part (offset, share) of a stage."""

    def __init__(self, parent: Progress, stage: str, offset: float, share: float, label: str):
        self.parent, self.stage, self.offset, self.share, self.label = parent, stage, offset, share, label

    def nn_callback(self, stage: str, epochs: int):
        def cb(epoch, step, steps_per_epoch, losses):
            try:
                local = (epoch + step / max(steps_per_epoch, 1)) / max(epochs, 1)
                loss = float(np.asarray(losses).reshape(-1)[0]) if losses is not None else float("nan")
                self.parent.report(self.stage, self.offset + self.share * local,
                                   f"{self.label} epoch {min(epoch + 1, epochs)}/{epochs} "
                                   f"loss {loss:.4g}")
            except Cancelled:
                return True
            except KeyboardInterrupt:
                self.parent.cancelled = True
                return True
            return False
        return cb

    def check(self, stage: str) -> None:
        self.parent.check(stage)


def style_targets(lib: Library, motions: List[LoadedMotion], action: str,
                  target_mode: str = "primitive"
                  ) -> Tuple[Dict[str, np.ndarray], Dict[str, str], Dict[str, List[float]]]:
    """Per primitive of the library: the style example's Gram target, where it came from,
    and the example's durations of that primitive (``style_instances`` gives the
    instances themselves). target_mode "primitive" (default): the
    Gram of the same primitive's instances in the example, all its windows where the
    primitive does not occur; "whole": all windows of the example for every primitive."""
    if target_mode not in ("primitive", "whole"):
        raise ValueError(f"target_mode must be 'primitive' or 'whole', got {target_mode!r}")
    from . import nn
    convae = lib.convae()
    window = lib.convae_config["window"]
    by_prim: Dict[str, List[np.ndarray]] = {}
    durs: Dict[str, List[float]] = {}
    wins = []
    for m in motions:
        try:
            segment_motion(m, action)
        except ValueError:
            m.primitives = []
        for name, clip, dur in primitive_clips(m, window):
            by_prim.setdefault(name, []).append(clip)
            durs.setdefault(name, []).append(dur)
        wins.append(make_windows(m.features, window, lib.settings.get("hop", window // 2)))
    t = window // 2
    filters = lib.convae_config["filters"]

    def gram_of(clips_raw: np.ndarray) -> np.ndarray:
        y = np.asarray(convae.encode(lib.normalise(clips_raw))).reshape(-1, t, filters)
        return np.asarray(nn.gram_mean(np.ascontiguousarray(y, dtype=np.float32)), dtype=np.float32)

    whole = gram_of(np.concatenate(wins))
    targets, sources = {}, {}
    for name in lib.primitive_names(action):
        if name in by_prim and target_mode == "primitive":
            targets[name] = gram_of(np.stack(by_prim[name]))
            sources[name] = f"instances ({len(by_prim[name])})"
        else:
            targets[name] = whole
            sources[name] = "whole example"
    return targets, sources, durs


def style_instances(lib: Library, motions: List[LoadedMotion], action: str
                    ) -> Dict[str, Tuple[np.ndarray, List[float]]]:
    """Per primitive: the example's instances (n, window, 66) un-normalised features,
    resampled like the training clips, with their durations; each primitive also gets
    the mirror images of its opposite-foot twin's instances (one example then serves
    both feet). Call after ``style_targets`` (which segments the motions)."""
    window = lib.convae_config["window"]
    raw: Dict[str, List[np.ndarray]] = {}
    durs: Dict[str, List[float]] = {}
    for m in motions:
        for name, clip, dur in primitive_clips(m, window):
            raw.setdefault(name, []).append(clip)
            durs.setdefault(name, []).append(dur)
    out = {}
    for name in lib.primitive_names(action):
        twin = mirror_name(name)
        clips = list(raw.get(name, [])) + [mirror_features(c) for c in raw.get(twin, [])
                                           if twin != name]
        d = list(durs.get(name, [])) + (list(durs.get(twin, [])) if twin != name else [])
        if clips:
            out[name] = (np.stack(clips).astype(np.float32), d)
    return out


def style_durations(lib: Library, action: str, durs: Dict[str, List[float]]) -> Dict[str, DurationModel]:
    """The style's timing: its own instances where seen (neutral spread), elsewhere the
    neutral model shifted by the style's mean log-duration ratio."""
    out, ratios = {}, []
    for name in lib.primitive_names(action):
        neutral = lib.primitives[name].duration
        if name in durs:
            m = float(np.mean(np.log(durs[name])))
            ratios.append(m - neutral.mean)
            d = np.asarray(durs[name])
            out[name] = DurationModel(m, neutral.std, float(min(neutral.lo, d.min() * 0.8)),
                                      float(max(neutral.hi, d.max() * 1.25)))
    shift = float(np.mean(ratios)) if ratios else 0.0
    for name in lib.primitive_names(action):
        if name not in out:
            n = lib.primitives[name].duration
            out[name] = DurationModel(n.mean + shift, n.std, n.lo * math.exp(min(shift, 0)),
                                      n.hi * math.exp(max(shift, 0)))
    return out


def add_style(library_path, name: str, example_files: Sequence, alpha: Optional[float] = None,
              epochs: Optional[int] = None, settings: Optional[TrainSettings] = None,
              progress: Optional[ProgressFn] = None, action: Optional[str] = None,
              target_mode: str = "primitive") -> Library:
    """Add (or replace) style `name` learned from example BVH files; rewrites the library
    file atomically without retraining the rest. Returns the updated Library.
    target_mode: see style_targets ("primitive" or "whole")."""
    if not name or not str(name).strip() or name == NEUTRAL or "/" in name:
        raise ValueError(f"style name {name!r} is not allowed (non-empty, no '/', not 'neutral')")
    if not example_files:
        raise ValueError("add_style: give at least one example BVH file")
    for f in example_files:
        if not os.path.isfile(os.fspath(f)):
            raise FileNotFoundError(f"style example '{os.fspath(f)}' does not exist")
    t_start = time.perf_counter()
    lib = Library.load(library_path)
    st = settings or TrainSettings.from_dict(lib.settings)
    alpha = float(alpha if alpha is not None else st.alpha)
    epochs = int(epochs if epochs is not None else st.epochs_style)
    if alpha < 0 or epochs < 1:
        raise ValueError(f"alpha must be >= 0 and epochs >= 1, got alpha={alpha}, epochs={epochs}")
    action = action or lib.actions[0]
    lib.graph(action)
    prog = Progress(progress, {"load": 0.5, "targets": 0.5, "cvae": 8.0, "save": 0.2})
    prog.begin("load")
    motions = [load_motion(f, lib.frame_time) for f in example_files]
    prog.end("load")
    prog.begin("targets")
    targets, sources, durs = style_targets(lib, motions, action, target_mode)
    examples = style_instances(lib, motions, action)
    timing = style_durations(lib, action, durs)
    prog.end("targets")

    if st.style_loss not in ("batch", "sample"):
        raise ValueError(f"style_loss must be 'batch' or 'sample', got {st.style_loss!r}")
    prog.begin("cvae")
    from . import nn
    t = lib.convae_config["window"] // 2
    prims = lib.primitive_names(action)
    sizes = {p: len(lib.primitives[p].clips) for p in prims}
    total = float(sum(sizes.values())) or 1.0
    done = 0.0
    params = {}
    posteriors: Dict[str, np.ndarray] = {}
    histories: Dict[str, List[float]] = {}
    convae = lib.convae()
    pool_durations: Dict[str, np.ndarray] = {}
    residuals: Dict[str, np.ndarray] = {}
    variations: Dict[str, np.ndarray] = {}
    for k, p in enumerate(prims):
        if p in examples:
            raw = examples[p][0]
            rec = lib.denormalise(np.asarray(convae.reconstruct(lib.normalise(raw))))
            residuals[p] = (raw - rec).mean(axis=0).astype(np.float32)
            if len(raw) > 1:
                variations[p] = (raw - raw.mean(axis=0)).astype(np.float32)
        x = encode_clips(convae, lib.primitives[p].clips, st.threads)
        x_ex, d_ex = None, None
        if p in examples and st.style_example_share > 0:
            x_ex = encode_clips(convae, lib.normalise(examples[p][0]), st.threads)
            d_ex = np.asarray(examples[p][1], dtype=np.float32)
        x_train = x
        if x_ex is not None:
            # the example's own instances join the content data, repeated to make up
            # style_example_share of it: the decoder then learns the style's manifold
            # from real styled steps, and the Gram loss generalises it to the neutral
            # variety (the Gram loss alone pushed decodes off the manifold: jerk 2-4x
            # real, diversity collapsed to 0.2-0.3; docs/quality.md)
            share = min(max(st.style_example_share, 0.0), 0.9)
            reps = max(1, int(round(share / (1.0 - share) * len(x) / len(x_ex))))
            x_train = np.ascontiguousarray(np.concatenate([x] + [x_ex] * reps), dtype=np.float32)
        vae = make_vae(lib.vae_config, lib.primitives[p].params, seed=st.seed)
        target = nn.StyleTarget(gram=targets[p], time=t, alpha=alpha,
                                prior_samples=st.prior_samples,
                                batch_mean=st.style_loss == "batch")
        sub = _SubProgress(prog, "cvae", done / total, sizes[p] / total, p)
        hist = _train_model(vae, x_train, sub, f"cvae:{p}", epochs=epochs, batch_size=st.batch_vae,
                            learning_rate=st.lr_style, seed=st.seed + 100 + k,
                            threads=st.threads, style=target, precision=st.precision)
        histories[p] = [float(h) for h in np.asarray(hist).reshape(len(hist), -1)[:, 0]]
        params[p] = np.array(vae.params, dtype=np.float32, copy=True)
        # the pool sampling draws from: the style's posteriors of the neutral clips, of
        # the example's instances, or both (style_pool), each with its own timing
        pool, pool_d = [], []
        if st.style_pool in ("neutral", "both") or x_ex is None:
            pool.append(x)
            pool_d.append(np.asarray(lib.primitives[p].durations, dtype=np.float32)
                          * np.float32(math.exp(timing[p].mean - lib.primitives[p].duration.mean)))
        if st.style_pool in ("example", "both") and x_ex is not None:
            pool.append(x_ex)
            pool_d.append(d_ex)
        mu, logvar = vae.encode(np.ascontiguousarray(np.concatenate(pool), dtype=np.float32))
        posteriors[p] = np.concatenate([mu, logvar], axis=1).astype(np.float32)
        pool_durations[p] = np.concatenate(pool_d).astype(np.float32)
        done += sizes[p]
    prog.end("cvae")

    prog.begin("save")
    lib.set_style(StyleModel(name=name, examples=[os.path.basename(os.fspath(f)) for f in example_files],
                             alpha=alpha, epochs=epochs,
                             decoders={p: v[-vae_decoder_size(lib.vae_config):] for p, v in params.items()},
                             durations=timing, target_source=sources,
                             seconds=time.perf_counter() - t_start, history=histories,
                             posteriors=posteriors, pool_durations=pool_durations,
                             residuals=residuals, variations=variations))
    lib.smoothing.pop(name, None)
    if st.calibrate_smoothing:
        _calibrate(lib, name, motions, action)
    lib.save(library_path)
    try:
        prog.end("save")
    except Cancelled:
        pass  # the file is already written: a cancel now comes too late and is ignored
    return lib
