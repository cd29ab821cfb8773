"""New motion from a style library: a walk through the motion graph, one sample per step.

``generate_motion(library, style, steps, seed, path, action, candidates)``:

1. the primitive sequence: a random walk of ``steps`` primitives from standing (a begin
   primitive) to standing (an end primitive) -- or of the nearest feasible length when the
   graph admits no walk of exactly ``steps`` (``len(result.primitives)`` tells); along a
   ``path`` the number of steps follows from the path length and the stride of the style
   being sampled (``style_strides``: its (C)VAE samples over its durations, with
   ``consistent`` applied), so slow, short-stepping styles take more steps; when the walk
   is about to end with more than an end step and a steady step of path left, it inserts
   another pair of steady steps first;
2. every step is sampled from its (C)VAE: z drawn around the posterior of one of its
   training steps (the aggregate posterior, ``sample_latents``; ``z="prior"`` is the paper's
   z ~ N(0, I), measured off the data) -> VAE decoder -> conv decoder -> un-normalise, plus
   the style's feature-space residual (``sample_steps``); the step keeps that training
   step's duration (shifted by the style's timing); without a path, of 16 training steps
   drawn the one that keeps the walk straight ahead is used (``straight_indices``), and all
   steps of one primitive are decoded in one batched call;
3. along a path (``path_mode="steer"``, the default) the steps are drawn as for a straight
   walk, the walk is made as long as the path (steps added or dropped before the end) and,
   once stitched, its heading is bent onto the path (``pathfollow.follow_path``: only the
   root's turning rate changes, so strides, speeds and poses stay the samples' own);
   ``path_mode="select"`` (or giving ``candidates``) instead draws ``candidates`` samples
   per step (default 300, one batched call) and keeps the one whose root ends closest to
   where the walk should be on the path, facing along it (measured off the manifold:
   docs/quality.md); optionally (``consistent=True``) each clip's root velocities are scaled so that over its
   sampled duration the root travels as far as the stance foot moves back in the body
   frame (``consistent_velocities``);
4. each clip is resampled from the window length to its duration and stitched in feature
   space (``stitching``: pose and velocity jumps spread over 10 frames on both sides),
   smoothed by the style's calibrated width (``Library.smoothing``) (then steered onto the
   path, step 3), integrated into world
   positions (``features_to_positions``) from the path start (or the origin facing +Z);
5. the positions are put on the skeleton's bone lengths (rotations fitted, FK: what the
   BVH export and the bake hold) and the feet cleaned (``footclean``): contacts pinned on
   the ground with two-bone leg IK. docs/quality.md gives the measurements behind each
   step.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Tuple

import numpy as np

from . import features
from . import skeleton as sk
from .footclean import clean_feet, rest_feet, smoothstep
from .library import NEUTRAL, Library
from .pathfollow import follow_path, root_track, travel_distance
from .stitching import DEFAULT_BLEND, integrate_root, settle, stitch
from .windows import resample

DEFAULT_CANDIDATES = 300
#: how a walk follows a path: "steer" samples typical steps as for a straight walk and
#: bends the root's heading onto the path (``pathfollow``); "select" keeps, per step, the
#: one of ``candidates`` samples whose root lands nearest the path (docs/quality.md)
PATH_MODES = ("steer", "select")
#: how a walk ends (``generate_motion(arrive=...)``): at walking speed on the last
#: touchdown, or slowed down to stand on it (``stitching.settle``)
ARRIVALS = ("walk", "stand")
DEFAULT_PATH_MODE = "steer"
#: Gaussian smoothing (frames) of the stitched 66-number frames: the decoder's small
#: errors, squeezed from the window length back to a step's real duration, become
#: high-frequency jitter that real capture does not have
SMOOTH_SIGMA = 0.5


@dataclass
class GeneratedMotion:
    """World joint positions (F, 21, 3) in metres (Y up) and what made them."""
    positions: np.ndarray
    frame_time: float
    primitives: List[Tuple[str, int, int]]   # (name, start_frame, n_frames)
    style: str = NEUTRAL
    features: Optional[np.ndarray] = None
    durations: List[float] = field(default_factory=list)
    sliding_before: float = float("nan")
    sliding_after: float = float("nan")
    path_error: Optional[float] = None
    seconds: float = 0.0
    step_styles: List[str] = field(default_factory=list)   # the style of each step

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])


#: how z is drawn: "posterior" (the default) samples the aggregate posterior: a training
#: clip's posterior N(mu_i, sigma_i^2), i uniform, with sigma scaled by Z_TEMPERATURE;
#: "prior" is the paper's z ~ N(0, I), which measured off the data (docs/quality.md)
Z_MODES = ("posterior", "prior")
DEFAULT_Z = "posterior"
Z_TEMPERATURE = 2.0
#: ... and for a style: its decoder, bent towards one example, narrows the variety of
#: what it decodes (diversity ratios 0.4-0.75 at 2.0, 0.47-0.76 at 3.0: docs/quality.md)
STYLE_Z_TEMPERATURE = 3.0


#: add the feature space's mean reconstruction error of the style's real steps to its
#: decoded steps (``Library.residual``): the autoencoder, learned from neutral walks,
#: pulls styled steps towards neutral (the active example's own steps through it: FD
#: 474 to real active walking, 126 with the correction; raw steps 120)
RESIDUAL = True

#: spread (log-seconds) of a step's duration around the duration of the training
#: instance whose posterior it was drawn from
DURATION_JITTER = 0.03


def sample_latents(library: Library, primitive: str, style: str, n: int,
                   rng: np.random.Generator, z: str = DEFAULT_Z,
                   temperature: Optional[float] = None, indices: Optional[np.ndarray] = None
                   ) -> Tuple[Optional[np.ndarray], Optional[np.ndarray]]:
    """((n, latent) latents, (n,) indices of the training instances they were drawn
    around: uniform, or ``indices``) for a primitive's (C)VAE decoder; (None, None) for
    the prior (decoded by the C sampler from its own seed) or where the library holds no
    posterior."""
    if z not in Z_MODES:
        raise ValueError(f"z must be one of {Z_MODES}, got {z!r}")
    if z == "prior":
        return None, None
    post = library.posterior(primitive, style)
    if post is None or len(post) == 0:
        return None, None
    if temperature is None:
        temperature = Z_TEMPERATURE if style == NEUTRAL else STYLE_Z_TEMPERATURE
    lat = post.shape[1] // 2
    i = rng.integers(0, post.shape[0], size=int(n)) if indices is None else \
        np.asarray(indices, dtype=np.int64) % post.shape[0]
    mu, logvar = post[i, :lat].astype(np.float64), post[i, lat:].astype(np.float64)
    eps = rng.standard_normal((int(n), lat))
    return (mu + float(temperature) * np.exp(0.5 * logvar) * eps).astype(np.float32), i


#: share of a styled step taken from the neutral decode of the same training step, moved
#: onto the style's mean step (``decode_latents``): the style decoder, bent towards one
#: example, narrows the variety of what it decodes (the active style's windows as alike as
#: its one example file's: diversity 0.47 of real active walking); the neutral decoder keeps
#: the variety of the neutral training walks (0: the style decoder alone; 0.5 / 0.7 / 1:
#: active diversity 0.61 / 0.72 / 0.92, masculine FD 87 / 111 / 167: docs/quality.md)
VARIATION_TRANSFER = 0.7
#: share of one of the style example's own instances (minus their mean,
#: ``StyleModel.variations``) added to every sampled step of the style: the style's
#: step-to-step variation, which neither decoder keeps (0 / 0.5 / 1: typical examples of
#: exhausted walking FD 142-151 / 95-96 / 80-84, diversity 0.35 / 0.59 / 0.73; masculine
#: FD 111 / 117 / 149: docs/quality.md)
EXAMPLE_VARIATION = 0.75


def mean_decodes(library: Library, primitive: str, style: str) -> Tuple[np.ndarray, np.ndarray]:
    """((window, 66) mean of the style's decoded latent-pool means, the same for neutral):
    the two mean steps ``decode_latents`` measures a step's variation against (cached)."""
    def make():
        post_s = library.posterior(primitive, style)
        post_n = library.posterior(primitive, NEUTRAL)
        k_s, k_n = post_s.shape[1] // 2, post_n.shape[1] // 2
        s = _decode(library, primitive, style, len(post_s), 0,
                    np.ascontiguousarray(post_s[:, :k_s])).mean(axis=0)
        m = _decode(library, primitive, NEUTRAL, len(post_n), 0,
                    np.ascontiguousarray(post_n[:, :k_n])).mean(axis=0)
        return s, m
    return library.derived(("mean_decodes", primitive, style), make)


def decode_latents(library: Library, primitive: str, style: str, n: int, seed: int,
                   lat: Optional[np.ndarray], idx: Optional[np.ndarray],
                   neutral_noise: float = Z_TEMPERATURE) -> np.ndarray:
    """(n, window, 66) un-normalised steps decoded from latents ``lat`` drawn around the
    latent-pool steps ``idx`` (``sample_latents``). For a style whose pool is the neutral
    training steps, the share ``VARIATION_TRANSFER`` of each step is the neutral decode of
    the same training step (its posterior, ``neutral_noise`` times its spread), moved from
    the neutral mean step onto the style's: the style's mean and the neutral variety; then
    ``EXAMPLE_VARIATION`` times one of the example's instances (drawn from ``seed``) minus
    their mean is added: the style's own step-to-step variety."""
    clips = _decode(library, primitive, style, n, seed, lat)
    if style == NEUTRAL or idx is None:
        return clips
    clips = _transfer_variation(library, primitive, style, n, seed, clips, idx, neutral_noise,
                                float(VARIATION_TRANSFER))
    var = library.style_models[style].variations.get(primitive)
    if var is not None and len(var) and EXAMPLE_VARIATION > 0:
        j = np.random.default_rng((int(seed) ^ 0xE1) & 0x7FFFFFFFFFFFFFFF).integers(0, len(var), n)
        clips = (clips + np.float32(EXAMPLE_VARIATION) * var[j]).astype(np.float32)
    return clips


def _transfer_variation(library: Library, primitive: str, style: str, n: int, seed: int,
                        clips: np.ndarray, idx: np.ndarray, neutral_noise: float,
                        lam: float) -> np.ndarray:
    """``clips`` with the share ``lam`` replaced by the neutral decode of the same pool
    steps moved onto the style's mean step (``decode_latents``)."""
    if lam <= 0:
        return clips
    post_n = library.posterior(primitive, NEUTRAL)
    post_s = library.posterior(primitive, style)
    if post_n is None or post_s is None or len(post_n) != len(post_s):
        return clips       # a pool that is not the neutral steps (style_pool "example")
    k = post_n.shape[1] // 2
    idx = np.asarray(idx, dtype=np.int64)
    lat_n = post_n[idx, :k].astype(np.float64)
    if neutral_noise > 0:
        eps = np.random.default_rng((int(seed) ^ 0x5EED) & 0x7FFFFFFFFFFFFFFF).standard_normal((len(idx), k))
        lat_n = lat_n + neutral_noise * np.exp(0.5 * post_n[idx, k:].astype(np.float64)) * eps
    neutral = _decode(library, primitive, NEUTRAL, n, seed, np.ascontiguousarray(lat_n, dtype=np.float32))
    s_mean, n_mean = mean_decodes(library, primitive, style)
    return ((1.0 - lam) * clips + lam * (neutral - n_mean + s_mean)).astype(np.float32)


def _decode(library: Library, primitive: str, style: str, n: int, seed: int,
            lat: Optional[np.ndarray]) -> np.ndarray:
    c = library.convae_config
    lean = library.motion_decoder(primitive, style)
    if lean is not None:   # a style of a lean library: z -> motion in one composed map
        if lat is None:    # the prior, drawn here from the seed
            lat = np.random.default_rng(int(seed) & 0x7FFFFFFFFFFFFFFF).standard_normal(
                (int(n), lean.sizes[0])).astype(np.float32)
        clips = lean.decode(lat).reshape(n, c["window"], c["channels"])
    else:
        vae = library.vae(primitive, style)
        if lat is None:
            x = np.asarray(vae.sample(int(n), seed), dtype=np.float32)
        else:
            x = np.asarray(vae.decode(lat), dtype=np.float32)
        y = np.ascontiguousarray(x.reshape(n, c["window"] // 2, c["filters"]))
        clips = np.asarray(library.convae().decode(y), dtype=np.float32).reshape(n, c["window"], c["channels"])
    clips = library.denormalise(clips)
    if RESIDUAL:
        res = library.residual(primitive, style)
        if res is not None:
            clips += res[None]
    return clips


def sample_clips(library: Library, primitive: str, style: str, n: int, seed: int,
                 z: str = DEFAULT_Z) -> np.ndarray:
    """n clips (n, window, 66) of un-normalised features sampled from a primitive's (C)VAE
    (latents drawn as ``z`` says: ``sample_latents``)."""
    return sample_steps(library, primitive, style, n, seed, z=z)[0]


def sample_steps(library: Library, primitive: str, style: str, n: int, seed: int,
                 rng: Optional[np.random.Generator] = None, z: str = DEFAULT_Z,
                 indices: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray]:
    """n steps of a primitive: clips (n, window, 66) and durations (n,) in seconds.
    With posterior latents each step keeps the timing of the training instance it was
    drawn around (shifted by the style's mean log-duration ratio, ``DURATION_JITTER``
    spread): a step's pose and its cadence belong together (an independent duration made
    strides and speeds that do not match). With the prior the duration model is sampled."""
    seed = int(seed) & 0x7FFFFFFFFFFFFFFF
    zrng = np.random.default_rng(seed)
    rng = rng if rng is not None else zrng
    lat, idx = sample_latents(library, primitive, style, n, zrng, z, indices=indices)
    clips = decode_latents(library, primitive, style, n, seed, lat, idx)
    model = library.duration_model(primitive, style)
    if idx is None:
        return clips, model.sample(int(n), rng)
    prim = library.primitives[primitive]
    base = library.pool_durations(primitive, style)
    shift = 0.0
    if base is None:   # a style without pool timing: the neutral clips' own, shifted
        base = np.asarray(prim.durations, dtype=np.float64)
        shift = model.mean - prim.duration.mean
    if len(base) != len(library.posterior(primitive, style)):
        return clips, model.sample(int(n), rng)
    d = base[idx] * np.exp(shift + DURATION_JITTER * rng.standard_normal(int(n)))
    return clips, np.clip(d, model.lo, model.hi)


_FOOT = {0: (15, 16), 1: (19, 20)}  # stance side -> (Foot, Toes) joints (left 0, right 1)


def stance_side(primitive: str) -> Optional[int]:
    short = primitive.split("_", 1)[-1].lower()
    return 0 if "leftstance" in short else 1 if "rightstance" in short else None


def consistent_velocities(clips: np.ndarray, durations: np.ndarray, primitive: str,
                          limits: Tuple[float, float] = (0.5, 2.0)) -> np.ndarray:
    """Scale each clip's root velocities (ground and turning) so that, played over its
    sampled duration, the root travels as far as the stance foot moves back in the body
    frame: the stance foot then stays planted. The pose (and its timing from the duration
    model) is kept; the stride comes from the pose, the cadence from the duration.
    Returns the scaled clips (K, T, 66)."""
    side = stance_side(primitive)
    out = np.array(clips, dtype=np.float32, copy=True)
    if side is None:
        return out
    a, t = _FOOT[side]
    foot = 0.5 * (out[:, :, 3 * a:3 * a + 3] + out[:, :, 3 * t:3 * t + 3])[:, :, [0, 2]].astype(np.float64)
    _, end, he = integrate_root(out, durations, (0.0, 0.0), 0.0)
    c, s = np.cos(he), np.sin(he)
    fx, fz = foot[:, -1, 0], foot[:, -1, 1]
    world_end = np.stack([fx * c + fz * s, -fx * s + fz * c], axis=1)
    need = -(world_end - foot[:, 0])
    denom = (end ** 2).sum(1)
    scale = np.where(denom > 1e-8, (need * end).sum(1) / np.maximum(denom, 1e-8), 1.0)
    scale = np.clip(scale, limits[0], limits[1])
    out[:, :, 63:66] *= scale[:, None, None].astype(np.float32)
    return out


#: without a path, each step's training instance is chosen among this many drawn at random
#: as the one that keeps the walk closest to a straight line ahead (turning steps learned
#: from turning capture otherwise add up to a random meander)
STRAIGHT_CANDIDATES = 16
STEER_STRAIGHT = True
#: ... steered onto that line aiming this far (m) ahead: far enough not to answer the
#: hips' sway of every step with a turn (at 0.7 m, as along an artist's path, straight walks
#: turned twice as fast as real ones at the step frequency; 3 m: the root's mean |turning
#: rate| 0.158 -> 0.104 rad/s (real 0.07-0.09), FD to the target neutral 29 -> 29, active
#: 82 -> 76, masculine 130 -> 107, exhausted 165 -> 163, youthful_003 166 -> 168, feminine
#: 89 -> 93: docs/quality.md)
STRAIGHT_LOOKAHEAD = 3.0
#: ... and the step's own turning (radians) counts this much in that choice
STRAIGHT_TURN_WEIGHT = 2.0


def instance_geometry(library: Library, primitive: str, style: str = NEUTRAL
                      ) -> Tuple[np.ndarray, np.ndarray]:
    """(end displacement (n, 2) in the step's start frame, heading change (n,)) of each
    step of the primitive's latent pool (``Library.posterior``): its posterior mean
    decoded and played over the pool's duration (cached on the library)."""
    def make():
        post = library.posterior(primitive, style)
        lat = post.shape[1] // 2
        # judged by the style decoder's own decode of each pool step: the full mix (the
        # neutral decode's turning included) filtered the neutral variety out again
        # (active diversity 0.72 -> 0.39, docs/quality.md)
        clips = _decode(library, primitive, style, len(post), 0,
                        np.ascontiguousarray(post[:, :lat]))
        d = library.pool_durations(primitive, style)
        if d is None or len(d) != len(post):
            d = np.full(len(post), math.exp(library.duration_model(primitive, style).mean))
        _, end, head = integrate_root(clips, d, (0.0, 0.0), 0.0)
        return end, head
    return library.derived(("geometry", primitive, style), make)


def instance_speeds(library: Library, primitive: str, style: str = NEUTRAL) -> np.ndarray:
    """Ground speed (m/s) of each step of the primitive's latent pool: its displacement
    (``instance_geometry``) over its duration."""
    def make():
        end, _ = instance_geometry(library, primitive, style)
        d = library.pool_durations(primitive, style)
        if d is None or len(d) != len(end):
            d = np.full(len(end), math.exp(library.duration_model(primitive, style).mean))
        return np.linalg.norm(end, axis=1) / np.maximum(d, 1e-3)
    return library.derived(("speeds", primitive, style), make)


def speed_range(library: Library, style: str = NEUTRAL, action: str = "walk"
                ) -> Tuple[float, float, float]:
    """(slow, natural, fast) walking speeds (m/s) of a style: the 10th percentile of its
    steady steps' speeds played ``TEMPO`` times slower, the median, and the 90th played
    ``TEMPO`` times faster: about the range a target speed (``generate_motion(speed=)``)
    is met in."""
    g = library.graph(action)
    names = [n for n in library.primitive_names(action) if n not in g.begin and n not in g.end]
    v = np.concatenate([instance_speeds(library, n, style) for n in names or
                        library.primitive_names(action)])
    lo, mid, hi = np.percentile(v, [10, 50, 90])
    return float(lo / TEMPO), float(mid), float(hi * TEMPO)


#: with a target speed, a step's relative speed error counts this much in its choice
SPEED_WEIGHT = 3.0


def straight_indices(library: Library, walk: Sequence[str], rng: np.random.Generator,
                     k: Optional[int] = None, heading: float = 0.0, style: str = NEUTRAL,
                     speed: Optional[float] = None) -> List[int]:
    """Per step of `walk`, the training instance (of k drawn) whose root motion keeps the
    walk nearest the straight line ahead (lateral offset in metres + heading error in
    radians), planned step by step from the instances' own displacements; with `speed`
    (m/s, one for all steps or one per step), also nearest that speed (``SPEED_WEIGHT`` x
    the relative error)."""
    k = STRAIGHT_CANDIDATES if k is None else int(k)
    speeds = None if speed is None else np.broadcast_to(np.asarray(speed, np.float64), (len(walk),))
    pos, head = np.zeros(2), float(heading)
    ahead = np.array([math.sin(heading), math.cos(heading)])
    out = []
    for i, name in enumerate(walk):
        end, dh = instance_geometry(library, name, style)
        cand = rng.integers(0, len(dh), size=int(k))
        c, s_ = math.cos(head), math.sin(head)
        e = end[cand]
        new = pos[None] + np.stack([e[:, 0] * c + e[:, 1] * s_, -e[:, 0] * s_ + e[:, 1] * c], 1)
        nh = head + dh[cand]
        lateral = np.abs(new[:, 0] * ahead[1] - new[:, 1] * ahead[0])
        cost = lateral + np.abs(wrap_angle(nh - heading)) + STRAIGHT_TURN_WEIGHT * np.abs(dh[cand])
        if speeds is not None:
            v = instance_speeds(library, name, style)[cand]
            cost = cost + SPEED_WEIGHT * np.abs(v - speeds[i]) / max(speeds[i], 0.1)
        j = int(np.argmin(cost))
        out.append(int(cand[j]))
        pos, head = new[j], float(nh[j])
    return out


#: along a path (steer mode), the walk's length is corrected at most this many times ...
MAX_LENGTH_FIXES = 4
#: ... and then its strides scaled by at most this share to stop at the path's end (the
#: foot clean-up takes up the difference: 3 % of a 0.7 m stride is 2 cm)
END_SCALE = 0.04


def _sample_walk(library: Library, walk: Sequence[str], style, rng: np.random.Generator,
                 seeds: np.ndarray, z: str, straight: bool, consistent: bool,
                 heading: float, speed: Optional[float] = None, action: str = "walk"
                 ) -> Tuple[List[np.ndarray], List[float]]:
    """(clips, durations) of every step of `walk`: one batched sample call per primitive
    (and style: `style` is one name or one per step); with posterior latents each step's
    training instance is chosen to keep the walk straight ahead (``straight_indices``,
    per run of steps in one style). Where the style changes, the first step of the new
    style is cross-faded from the old style's decode of it (``STYLE_BLEND``)."""
    styles = [style] * len(walk) if isinstance(style, str) else list(style)
    if callable(speed):   # a speed profile over the distance walked: one target per step
        speed = step_speeds(library, walk, styles, speed)
    picks = [None] * len(walk)
    if z != "prior" and straight:
        h = heading
        for a, b in _runs(styles):
            sp = None if speed is None else np.broadcast_to(np.asarray(speed, np.float64), (len(walk),))[a:b]
            part = straight_indices(library, walk[a:b], rng, heading=h, style=styles[a], speed=sp)
            picks[a:b] = part
    changes = [i for i in range(1, len(walk)) if styles[i] != styles[i - 1]]
    order = {}
    for i, name in enumerate(walk):
        order.setdefault((name, styles[i]), []).append(i)
    for i in changes:   # the old style's decode of each first step in a new style
        order.setdefault((walk[i], styles[i - 1], "blend"), []).append(i)
    clips = [None] * len(walk)
    faded = {}
    g = library.graph(action)
    for k, (key, idx) in enumerate(sorted(order.items(), key=lambda kv: tuple(map(str, kv[0])))):
        name, st = key[0], key[1]
        sel = None if picks[idx[0]] is None else np.array([picks[i] for i in idx])
        if len(key) == 3:   # picks belong to the new style's pool: draw the old one's own
            sel = None
        batch, d = sample_steps(library, name, st, len(idx), int(seeds[k % len(seeds)]), rng, z,
                                indices=sel)
        if consistent:
            batch = consistent_velocities(batch, d, name)
        if speed is not None and name not in g.begin and name not in g.end:
            target = np.broadcast_to(np.asarray(speed, np.float64), (len(walk),))[idx]
            batch, d = retime_steps(batch, d, target)   # starts and stops keep their own
        for j, i in enumerate(idx):
            if len(key) == 3:
                faded[i] = (batch[j], float(d[j]))
            else:
                clips[i] = (batch[j], float(d[j]))
    for i, (old, d_old) in faded.items():
        new, d_new = clips[i]
        T = new.shape[0]
        w = np.array([smoothstep(t / max(T - 1, 1)) for t in range(T)], dtype=np.float32)
        clips[i] = ((1.0 - w)[:, None] * old + w[:, None] * new, 0.5 * (d_old + d_new))
    return [c for c, _ in clips], [d for _, d in clips]


def _runs(items: Sequence) -> List[Tuple[int, int]]:
    """[start, end) of the runs of equal consecutive items."""
    out, a = [], 0
    for i in range(1, len(items) + 1):
        if i == len(items) or items[i] != items[a]:
            out.append((a, i))
            a = i
    return out


def step_styles(library: Library, walk: Sequence[str], style: str,
                changes: Sequence[Tuple[float, str]]) -> List[str]:
    """The style of each step of `walk`: `style`, then each (metres walked, style) of
    `changes` from the first step that starts past its mark (distance counted in the
    styles' typical strides)."""
    marks = sorted((float(m), str(st)) for m, st in changes)
    for m, st in marks:
        if not (math.isfinite(m) and m >= 0):
            raise ValueError(f"style change at {m!r} m: expected a distance >= 0 metres")
        library.check_style(st)
    out, walked, cur = [], 0.0, style
    for name in walk:
        for m, st in marks:
            if walked >= m:
                cur = st
        out.append(cur)
        end, _ = instance_geometry(library, name, cur)
        walked += float(np.median(np.linalg.norm(end, axis=1)))
    return out


def step_speeds(library: Library, walk: Sequence[str], style, profile) -> np.ndarray:
    """Target speed (m/s) of each step of `walk` from a speed profile ``profile(metres
    walked so far)``, the distance counted in the style's typical strides (`style`: one
    name or one per step)."""
    styles = [style] * len(walk) if isinstance(style, str) else list(style)
    out = np.empty(len(walk))
    walked = 0.0
    for i, name in enumerate(walk):
        style = styles[i]
        v = float(profile(walked))
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"speed profile gave {v!r} m/s at {walked:.2f} m: expected a "
                             "positive number")
        out[i] = v
        end, _ = instance_geometry(library, name, style)
        walked += float(np.median(np.linalg.norm(end, axis=1)))
    return out


#: a step may be played at most this much faster (and 1/TEMPO slower) to meet a target
#: speed: its cadence changes, its stride and its planted feet stay as they are
TEMPO = 1.2


def retime_steps(clips: np.ndarray, durations: np.ndarray, speed,
                 tempo: float = TEMPO) -> Tuple[np.ndarray, np.ndarray]:
    """Steps (K, T, 66) played faster or slower (each by at most `tempo`) towards `speed`
    m/s: durations divided and the root's velocities (ground and turning) multiplied by
    the same rate, so the stride and the planted feet are kept."""
    c = np.array(clips, dtype=np.float32, copy=True)
    d = np.asarray(durations, dtype=np.float64)
    _, end, turn = integrate_root(c, d, (0.0, 0.0), 0.0)
    # forward progress (the step's sideways sway does not count), over its duration
    ahead = end[:, 0] * np.sin(0.5 * turn) + end[:, 1] * np.cos(0.5 * turn)
    v = np.maximum(ahead, 0.0) / np.maximum(d, 1e-3)
    rate = np.clip(np.asarray(speed, np.float64) / np.maximum(v, 1e-3), 1.0 / tempo, tempo)
    c[:, :, 63:66] *= rate[:, None, None].astype(np.float32)
    return c, d / rate


def _join(clips: Sequence[np.ndarray], durations: Sequence[float], frame_time: float,
          blend: int, sigma) -> Tuple[np.ndarray, list]:
    """Steps resampled to their durations, stitched (``stitching``) and smoothed by `sigma`
    frames (one width, or one per step: each step gets its own, changing over the step
    where it changes): (features (F, 66), spans (start, frames) of each step)."""
    resampled = [resample(c, _clip_frames(d, frame_time)) for c, d in zip(clips, durations)]
    feats, spans = stitch(resampled, blend=blend)
    widths = [float(sigma)] * len(spans) if np.isscalar(sigma) else [float(v) for v in sigma]
    smoothed = {w: (features.gaussian_smooth_numpy(feats, w).astype(np.float32) if w > 0 else feats)
                for w in set(widths)}
    if len(smoothed) == 1:
        return smoothed[widths[0]], spans
    weights = {w: np.zeros(feats.shape[0], np.float32) for w in smoothed}
    for k, (start, n) in enumerate(spans):
        w_new = widths[k]
        w_old = widths[k - 1] if k > 0 else w_new
        ramp = np.array([smoothstep(t / max(n - 1, 1)) for t in range(n)], np.float32)
        weights[w_new][start:start + n] = ramp if w_old != w_new else 1.0
        if w_old != w_new:
            weights[w_old][start:start + n] = 1.0 - ramp
    out = sum(weights[w][:, None] * smoothed[w] for w in smoothed)
    return out.astype(np.float32), spans


def _path_miss(clips: Sequence[np.ndarray], durations: Sequence[float], frame_time: float,
               blend: int, sigma, poly: "Polyline", heading: float,
               lookahead: Optional[float] = None) -> float:
    """Metres the joined walk, steered onto `poly`, stops short of the path's end (negative:
    past it)."""
    feats, h0 = follow_path(_join(clips, durations, frame_time, blend, sigma)[0], frame_time,
                            poly, heading, lookahead)
    return path_end_miss(feats, frame_time, poly, h0)


def path_end_miss(features: np.ndarray, frame_time: float, poly: "Polyline",
                  heading: float) -> float:
    """Metres from where the walk of `features` (integrated from the path's start and
    `heading`) stops to the path's end, measured along the path; negative past the end."""
    pos, _, _ = root_track(features, frame_time, poly.p[0], heading)
    _, s = poly.distance(pos[-1:])
    if s[0] < poly.length - 1e-6:
        return float(poly.length - s[0])
    end, tangent = poly.point(poly.length)
    return -float((pos[-1] - end) @ np.array([math.sin(tangent), math.cos(tangent)]))


def _clip_frames(duration: float, frame_time: float) -> int:
    return max(2, int(round(duration / frame_time)) + 1)


def path_polyline(path) -> np.ndarray:
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 2:
        raise ValueError(f"path must be (N >= 2, 2) ground points (x, z), got shape {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError("path contains NaN or infinity")
    keep = np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-9])
    p = p[keep]
    if p.shape[0] < 2:
        raise ValueError("path has zero length")
    return p


def remove_small_loops(points: np.ndarray, max_loop: float) -> np.ndarray:
    """A ground polyline (N, 2) with every loop of at most `max_loop` metres cut out: where
    segment i crosses a later segment j (not its neighbour) within that much path, the
    points between are replaced by the crossing. Offsetting a curve sideways by more than
    its radius makes such loops (a lane that turns back on itself, which a walker cannot
    follow); longer crossings (a route that crosses itself on purpose) are kept."""
    p = np.asarray(points, dtype=np.float64)
    out = [p[0]]
    i = 0
    n = len(p)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    while i < n - 1:
        a, b = p[i], p[i + 1]
        cut = None
        for j in range(i + 2, n - 1):
            if cum[j] - cum[i + 1] > max_loop:
                break
            c, d = p[j], p[j + 1]
            r, q = b - a, d - c
            den = r[0] * q[1] - r[1] * q[0]
            if abs(den) < 1e-12:
                continue
            t = ((c - a)[0] * q[1] - (c - a)[1] * q[0]) / den
            u = ((c - a)[0] * r[1] - (c - a)[1] * r[0]) / den
            if 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0:
                cut = (j, a + t * r)
        if cut is None:
            out.append(b)
            i += 1
        else:   # the farthest crossing within reach: the whole loop goes
            j, x = cut
            out.append(x)
            out.append(p[j + 1])
            i = j + 1
    return path_polyline(np.array(out))


class Polyline:
    """Arc-length parametrised 2D polyline."""

    def __init__(self, points: np.ndarray):
        self.p = points
        seg = np.diff(points, axis=0)
        self.len = np.linalg.norm(seg, axis=1)
        self.cum = np.concatenate([[0.0], np.cumsum(self.len)])
        self.dir = seg / self.len[:, None]
        self.length = float(self.cum[-1])

    def point(self, s: float) -> Tuple[np.ndarray, float]:
        """(point, heading of the tangent) at arc length s (clamped)."""
        s = min(max(s, 0.0), self.length)
        i = int(min(np.searchsorted(self.cum, s, side="right") - 1, len(self.len) - 1))
        pt = self.p[i] + self.dir[i] * (s - self.cum[i])
        return pt, math.atan2(self.dir[i, 0], self.dir[i, 1])

    def distance(self, q: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """(distances (K,), arc lengths (K,)) of the nearest path points to points q (K, 2)."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, 2)
        a = self.p[:-1][None]                                    # (1, S, 2)
        t = ((q[:, None] - a) * self.dir[None]).sum(-1)          # (K, S)
        t = np.clip(t, 0.0, self.len[None])
        near = a + t[..., None] * self.dir[None]
        d = np.linalg.norm(q[:, None] - near, axis=-1)
        k = d.argmin(axis=1)
        rows = np.arange(q.shape[0])
        return d[rows, k], self.cum[k] + t[rows, k]


def wrap_angle(a):
    """Angles (radians, a number or an array) wrapped into [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def typical_strides(library: Library, action: str) -> dict:
    """Median root displacement (m) of each primitive's training clips."""
    out = {}
    for name in library.primitive_names(action):
        p = library.primitives[name]
        raw = library.denormalise(p.clips)
        _, end, _ = integrate_root(raw, p.durations, (0.0, 0.0), 0.0)
        out[name] = float(np.median(np.linalg.norm(end, axis=1)))
    return out


STRIDE_SAMPLES = 64  # samples per primitive to estimate a style's stride along a path


def style_strides(library: Library, action: str, style: str = NEUTRAL, consistent: bool = False,
                  n: int = STRIDE_SAMPLES, seed: int = 0, z: str = DEFAULT_Z) -> dict:
    """Median root displacement (m) of each primitive as sampled for `style`: n clips from
    its (C)VAE played over durations from the style's duration model (with
    ``consistent_velocities`` when `consistent`), the way ``generate_motion`` makes them.
    Slow styles (old, tired, ...) step shorter than the neutral training clips."""
    rng = np.random.default_rng([int(seed) & 0x7FFFFFFF, 0x5717])
    out = {}
    for k, name in enumerate(library.primitive_names(action)):
        clips, d = sample_steps(library, name, style, n, int(rng.integers(0, 2**62)), rng, z)
        if consistent:
            clips = consistent_velocities(clips, d, name)
        _, end, _ = integrate_root(clips, d, (0.0, 0.0), 0.0)
        out[name] = float(np.median(np.linalg.norm(end, axis=1)))
    return out


def _stride_summary(g, stride: dict) -> Tuple[float, float, float]:
    """(begin, end, steady) mean strides (m) of a graph's primitives."""
    begin = float(np.mean([stride[b] for b in g.begin])) if g.begin else 0.0
    end = float(np.mean([stride[e] for e in g.end])) if g.end else 0.0
    steady = [v for k, v in stride.items() if k not in g.begin and k not in g.end]
    ds = max(float(np.mean(steady)) if steady else max(begin, end, 0.3), 0.05)
    return begin, end, ds


def steps_for_path(library: Library, action: str, length: float, style: Optional[str] = None,
                   consistent: bool = False, seed: int = 0, strides: Optional[dict] = None) -> int:
    """Number of primitives whose strides cover a path of `length` metres: `strides`, or the
    strides of `style` as sampled (``style_strides``), or without a style the training
    clips' (``typical_strides``)."""
    g = library.graph(action)
    if strides is not None:
        stride = strides
    elif style is None:
        stride = typical_strides(library, action)
    else:
        stride = style_strides(library, action, style, consistent=consistent, seed=seed)
    begin, end, ds = _stride_summary(g, stride)
    # a begin and an end step where the graph has them (a library of steady steps only
    # has neither: counting two for them made every path walk two steps too long)
    want = bool(g.begin) + bool(g.end) + max(0, int(round((length - begin - end) / ds)))
    lengths = g.possible_lengths(max(want + 6, 8))
    if not lengths:
        raise ValueError(f"motion graph '{action}' admits no walk from standing to standing")
    return min(lengths, key=lambda n: (abs(n - want), n))


def generate_motion(library: Library, style: str = NEUTRAL, steps: int = 10, seed: int = 0,
                    path=None, action: str = "walk", candidates: Optional[int] = None,
                    clean: bool = True, blend: int = DEFAULT_BLEND, consistent: bool = False,
                    z: str = DEFAULT_Z, rigid: bool = True, straight: bool = True,
                    smooth: Optional[float] = None, path_mode: Optional[str] = None,
                    speed=None, ground=None, style_changes: Sequence[Tuple[float, str]] = (),
                    path_lookahead: Optional[float] = None,
                    arrive: str = "walk",
                    strides: Optional[dict] = None) -> GeneratedMotion:
    """Generate one motion (see the module doc). path: (N, 2) ground points (x, z) in metres;
    path_mode "steer" or "select" (``PATH_MODES``; None: "select" when `candidates` is
    given, else "steer"); speed: target walking speed (m/s), or a function of the metres
    walked giving it, met by the choice of steps (``speed_range``) and by playing each at
    most ``TEMPO`` times faster or slower; ground: a terrain ``ground(x, z) -> y`` (arrays,
    metres; ``terrain.HeightField``) the walk is put on, planted feet on its surface
    (``terrain.place_on_ground``; with ``clean=True``); style_changes: (metres walked,
    style) marks from which the walk changes style, cross-fading over the first step of
    the new style; path_lookahead: metres ahead on the path the walk aims at
    (``pathfollow.LOOKAHEAD``; smaller follows tighter, for planned crowd tracks);
    arrive: "walk" ends on the last step's touchdown at walking speed, "stand" slows the
    last ``stitching.SETTLE_SECONDS`` down to rest on that touchdown, both feet planted, on
    the same spot (``ARRIVALS``; a crowd agent arriving at its goal);
    strides: the style's stride per primitive (m, as ``style_strides`` gives) to size the
    walk to the path with (None: estimated from this seed's own draws; a crowd passes one
    estimate for all its walks of a style)."""
    if arrive not in ARRIVALS:
        raise ValueError(f"arrive must be one of {ARRIVALS}, got {arrive!r}")
    t0 = time.perf_counter()
    library.check_style(style)
    graph = library.graph(action)
    rng = np.random.default_rng(seed)
    ft = library.frame_time
    poly = None
    if path is not None:
        poly = Polyline(path_polyline(path))
        if strides is None:
            strides = style_strides(library, action, style, consistent=consistent, seed=seed, z=z)
        steps = steps_for_path(library, action, poly.length, strides=strides)
        _, end_stride, steady_stride = _stride_summary(graph, strides)
        start_pos, start_heading = poly.p[0].copy(), poly.point(0.0)[1]
        n_cand = DEFAULT_CANDIDATES if candidates is None else int(candidates)
    else:
        start_pos, start_heading = np.zeros(2), 0.0
        n_cand = 1 if candidates is None else int(candidates)
    if n_cand < 1:
        raise ValueError(f"candidates must be >= 1, got {n_cand}")
    if speed is not None and not callable(speed) and \
            not (math.isfinite(float(speed)) and float(speed) > 0):
        raise ValueError(f"speed must be a positive number of m/s (or a function of the "
                         f"metres walked), got {speed!r}")
    if path_mode is None:
        path_mode = "select" if candidates is not None else DEFAULT_PATH_MODE
    if path_mode not in PATH_MODES:
        raise ValueError(f"path_mode must be one of {PATH_MODES}, got {path_mode!r}")
    steer = poly is not None and path_mode == "steer"
    if steer:
        n_cand = 1
    walk = graph.walk(int(steps), rng, exact=False)
    seeds = rng.integers(0, 2**62, size=len(walk) + 1)

    chosen: List[np.ndarray] = []
    durations: List[float] = []

    def styles_of(w):   # one style, or one per step where the style changes along the way
        return step_styles(library, w, style, style_changes) if style_changes else style

    def sigma_of(w):
        if smooth is not None:
            return float(smooth)
        st = styles_of(w)
        if isinstance(st, str):
            return library.smoothing.get(st, SMOOTH_SIGMA)
        return [library.smoothing.get(x, SMOOTH_SIGMA) for x in st]

    sigma = sigma_of(walk)
    if style_changes and not (n_cand == 1 and (poly is None or steer)):
        raise ValueError("style_changes work with the default path mode (steer), not 'select'")
    if n_cand == 1 and (poly is None or steer):
        state = rng.bit_generator.state
        chosen, durations = _sample_walk(library, walk, styles_of(walk), rng, seeds, z, straight,
                                         consistent, float(start_heading), speed, action)
        if steer:
            # the walk's length onto the path's: add or drop steps before the end while
            # that brings the sampled walk's distance nearer (the same draws otherwise)
            miss = _path_miss(chosen, durations, ft, blend, sigma, poly, float(start_heading),
                              path_lookahead)
            for _ in range(MAX_LENGTH_FIXES):
                change = int(round(miss / max(steady_stride, 0.05)))
                if change == 0:
                    break
                longer = graph.resized(walk, len(walk) + change)
                if longer is None:
                    break
                rng.bit_generator.state = state   # the same draws, one pair more or less
                sigma2 = sigma_of(longer)
                c2, d2 = _sample_walk(library, longer, styles_of(longer), rng, seeds, z,
                                      straight, consistent, float(start_heading), speed, action)
                miss2 = _path_miss(c2, d2, ft, blend, sigma2, poly,
                                   float(start_heading), path_lookahead)
                if abs(miss2) >= abs(miss):
                    break
                walk, chosen, durations, miss, sigma = longer, c2, d2, miss2, sigma2
    else:
        pos, head = np.asarray(start_pos, dtype=np.float64), float(start_heading)
        s_done = 0.0
        i = 0
        while i < len(walk):
            if poly is not None and i == len(walk) - 1 and i >= 2 and len(walk) < 4 * steps + 8:
                # about to end: if more than an end step and a steady step of path remain
                # (the sampled steps came out shorter than estimated), walk one more pair of
                # steady steps first (same feet, so the end primitive still follows)
                a, b = walk[i - 2], walk[i - 1]
                if (poly.length - s_done > end_stride + steady_stride
                        and a not in graph.begin and b not in graph.begin
                        and a in graph.successors(b) and b in graph.successors(a)):
                    walk[i:i] = [a, b]
                    seeds = np.concatenate([seeds, rng.integers(0, 2**62, size=2)])
            name = walk[i]
            batch, d = sample_steps(library, name, style, n_cand, int(seeds[i]), rng, z)
            if consistent:
                batch = consistent_velocities(batch, d, name)
            _, ends, heads = integrate_root(batch, d, pos, head)
            if poly is not None:
                remaining = len(walk) - i
                s_goal = poly.length if remaining == 1 else s_done + (poly.length - s_done) / remaining
                goal, tangent = poly.point(s_goal)
                cost = np.linalg.norm(ends - goal[None], axis=1) + 0.2 * np.abs(wrap_angle(heads - tangent))
                k = int(np.argmin(cost))
            else:
                k = 0
            chosen.append(batch[k])
            durations.append(float(d[k]))
            pos, head = ends[k], float(heads[k])
            if poly is not None:
                s_done = float(poly.distance(pos[None])[1][0])
            i += 1

    feats, spans = _join(chosen, durations, ft, blend, sigma)
    feats_unsteered = feats
    if steer:
        h_in = float(start_heading)
        feats, start_heading = follow_path(feats, ft, poly, h_in, path_lookahead)
        # the last fraction of a step: every stride a little longer or shorter (at most
        # END_SCALE), so that the walk stops at the path's end
        miss = path_end_miss(feats, ft, poly, start_heading)
        travel = travel_distance(feats, ft)
        if travel > 0.5 and abs(miss) > 0.02:
            scale = float(np.clip((travel + miss) / travel, 1.0 - END_SCALE, 1.0 + END_SCALE))
            raw = feats_unsteered.copy()
            raw[:, [features.VELOCITY_X, features.VELOCITY_Z]] *= scale
            feats, start_heading = follow_path(raw, ft, poly, h_in, path_lookahead)
    elif poly is None and STEER_STRAIGHT and feats.shape[0] > 2:
        ahead = np.array([math.sin(start_heading), math.cos(start_heading)])
        line = Polyline(np.stack([start_pos, start_pos + ahead * (travel_distance(feats, ft) + 5.0)]))
        feats, start_heading = follow_path(feats, ft, line, float(start_heading),
                                           STRAIGHT_LOOKAHEAD)
    if arrive == "stand":
        n0 = feats.shape[0]
        feats = settle(feats, ft)
        settle_frames = 2 * (feats.shape[0] - n0)   # the slowed-down tail
        spans = list(spans[:-1]) + [(spans[-1][0], spans[-1][1] + feats.shape[0] - n0)]
    positions = features.features_to_positions(feats, ft, start_position=tuple(start_pos),
                                               start_heading=float(start_heading))
    before = after = float("nan")
    prims = [(n, s, c) for n, (s, c) in zip(walk, spans)]
    bones = None
    if rigid and list(library.skeleton.joint_names) == list(sk.CANONICAL_JOINTS):
        # onto the skeleton's fixed bone lengths first (what the BVH export and the bake
        # hold), so that the foot clean-up below is the last word on the feet
        from .export import rigid_positions
        positions = rigid_positions(positions, library.skeleton)
        bones = library.skeleton.bone_lengths()
    if clean and positions.shape[0] > 3:
        positions, stats = clean_feet(positions, ft, bone_lengths=bones, primitives=prims)
        before, after = stats["sliding_before"], stats["sliding_after"]
        if arrive == "stand":
            positions = rest_feet(positions, settle_frames, bones)
        if ground is not None:
            from .terrain import place_on_ground
            positions = place_on_ground(positions, ft, ground, bones, prims)
    st = styles_of(walk) if (n_cand == 1 and (poly is None or steer)) else style
    out = GeneratedMotion(positions=positions, frame_time=ft, primitives=prims, style=style,
                          features=feats, durations=durations, sliding_before=before,
                          sliding_after=after,
                          step_styles=[st] * len(walk) if isinstance(st, str) else list(st))
    if poly is not None:
        out.path_error = path_error(positions, poly.p)
    out.seconds = time.perf_counter() - t0
    return out


def path_error(positions: np.ndarray, path) -> float:
    """Mean distance (m) of the hips' ground track from the path, plus the distance of the
    final position from the path's end, halved (both matter)."""
    poly = Polyline(path_polyline(path))
    track = np.asarray(positions)[:, 0, [0, 2]]
    d, _ = poly.distance(track)
    end = float(np.linalg.norm(track[-1] - poly.p[-1]))
    return float(0.5 * (d.mean() + end))


def parse_path(text: str) -> np.ndarray:
    """'x,z x,z ...' (metres) -> (N, 2) array; ValueError naming the bad point."""
    pts = []
    for i, tok in enumerate(text.replace(";", " ").split()):
        parts = tok.split(",")
        if len(parts) != 2:
            raise ValueError(f"path point {i + 1} '{tok}': expected 'x,z' (two numbers "
                             "separated by a comma, metres)")
        try:
            pts.append((float(parts[0]), float(parts[1])))
        except ValueError:
            raise ValueError(f"path point {i + 1} '{tok}': expected numbers 'x,z'") from None
    if len(pts) < 2:
        raise ValueError(f"a path needs at least two points 'x,z x,z ...', got {len(pts)}")
    return path_polyline(np.array(pts))


__all__ = ["GeneratedMotion", "generate_motion", "sample_clips", "parse_path", "path_error",
           "remove_small_loops",
           "Sequence"]
