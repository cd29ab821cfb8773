#!/usr/bin/env python3
"""LocoStyle's procedural walk generator: the bundled sample motion in samples/bvh/.

Writes BVH walks on the 21-joint canonical skeleton (Hips as the root, Y up,
centimetres, 30 fps, an adult of about 1.75 m): neutral walks with natural variation
and short example clips in three styles (old, proud, tired).  Deterministic for a
seed: ``/usr/bin/python3 samples/generate.py`` rewrites byte-identical files.

How a walk is made (all in metres and seconds, then written in centimetres):

1. **Footsteps first.**  A step plan gives every step's length, swing time and
   double-support time: from standing, a short first step, a longer second one,
   steady steps (with a little jitter), a shorter stopping step and a closing step
   that brings the feet side by side.  Each footstep is a fixed footprint (ankle
   position with the foot flat, and the foot's yaw) laid along the walker's path, a
   ground curve given by its curvature (straight, or gently curving for most
   neutral walks).
2. **Feet.**  A stance foot never slides: after heel strike it rolls down about the
   heel, stays flat, then rolls up about the ball of the foot (the Toes joint stays
   put) until toe-off.  A swing foot follows a Hermite curve from toe-off to the next
   heel strike, lifted by a clearance bump.
3. **Pelvis.**  Its forward position passes through the midpoint of the two feet
   at every heel strike (a monotone cubic, so it starts and stops smoothly), it sways
   towards the stance foot, turns and tilts with the gait phase, and its height is
   the highest the legs allow (stance knee bent by ``knee_reach``), smoothed.
4. **Legs** by analytic two-bone IK (hip -> ankle, knee pointing forward); **spine,
   head and arms** by gait-phase driven angles (arm swing opposite to the legs,
   thorax counter-rotation, gaze stabilised with a style-dependent pitch).
5. Local joint rotations are written as ZXY Euler angles (``R = Rz Rx Ry``).

Styles are parameter sets (``STYLES``) applied to the same machinery: old (stooped,
slow, short steps, small arm swing, bent knees), proud (upright chest, head up, long
steps, big arm swing) and tired (head down, slumped, slow, feet dragging low).

Usage::

    /usr/bin/python3 samples/generate.py                 # samples/bvh/ (the bundled set)
    /usr/bin/python3 samples/generate.py --out DIR       # the same set somewhere else
    /usr/bin/python3 samples/generate.py --out DIR --neutral 40 --seed 7 --examples 3
"""
from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT / "addon") not in sys.path:
    sys.path.insert(0, str(ROOT / "addon"))

FPS = 30
FRAME_TIME = 1.0 / FPS
DEFAULT_SEED = 2019
DEFAULT_NEUTRAL = 24
DEFAULT_EXAMPLES = 2
PRECISION = 3            # decimals written to the BVH files
FILE_PREFIX = "dataset-synthetic"   # names follow the mocap scheme: {prefix}_{content}_{style}_{id}

# ---------------------------------------------------------------------------------------
# Skeleton: 21 canonical joints, rest pose = T-pose facing +Z, left = +X, centimetres.
JOINTS = (
    "Hips", "Spine", "Chest", "Neck", "Head",
    "Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L",
    "Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R",
    "UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L",
    "UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R",
)
PARENTS = (-1, 0, 1, 2, 3, 2, 5, 6, 7, 2, 9, 10, 11, 0, 13, 14, 15, 0, 17, 18, 19)
J = {name: i for i, name in enumerate(JOINTS)}

HIPS_HEIGHT = 97.0       # rest height of the Hips joint (cm)
THIGH = 42.0             # hip joint -> knee (cm)
SHANK = 42.0             # knee -> ankle (cm)
ANKLE_HEIGHT = 8.0       # ankle above the sole with the foot flat (cm)
HIP_OFFSET = (9.0, -5.0, 0.0)          # Hips -> UpperLeg_L (mirror x for the right)
TOE_OFFSET = (0.0, -3.3, 12.5)         # Foot -> Toes (the ball of the foot)
HEEL_OFFSET = (0.0, -ANKLE_HEIGHT, -5.0)   # Foot -> back of the heel on the sole (no joint)
TOE_TIP_OFFSET = (0.0, -4.2, 6.5)      # Toes -> tip of the toes on the sole (End Site)

OFFSETS_CM = np.array([
    (0.0, HIPS_HEIGHT, 0.0),   # Hips (its position channels replace this)
    (0.0, 10.0, -1.0),         # Spine
    (0.0, 15.0, -1.0),         # Chest
    (0.0, 23.0, 1.0),          # Neck
    (0.0, 10.0, 2.0),          # Head
    (3.0, 19.0, 1.0),          # Shoulder_L
    (15.0, 0.0, -1.0),         # UpperArm_L
    (29.0, 0.0, 0.0),          # LowerArm_L
    (26.0, 0.0, 0.0),          # Hand_L
    (-3.0, 19.0, 1.0),         # Shoulder_R
    (-15.0, 0.0, -1.0),        # UpperArm_R
    (-29.0, 0.0, 0.0),         # LowerArm_R
    (-26.0, 0.0, 0.0),         # Hand_R
    HIP_OFFSET,                # UpperLeg_L
    (0.0, -THIGH, 0.0),        # LowerLeg_L
    (0.0, -SHANK, 0.0),        # Foot_L
    TOE_OFFSET,                # Toes_L
    (-HIP_OFFSET[0], HIP_OFFSET[1], HIP_OFFSET[2]),  # UpperLeg_R
    (0.0, -THIGH, 0.0),        # LowerLeg_R
    (0.0, -SHANK, 0.0),        # Foot_R
    TOE_OFFSET,                # Toes_R
], dtype=np.float64)
END_SITES = ((J["Head"], (0.0, 18.0, 1.0)),
             (J["Hand_L"], (18.0, 0.0, 0.0)),
             (J["Hand_R"], (-18.0, 0.0, 0.0)),
             (J["Toes_L"], TOE_TIP_OFFSET),
             (J["Toes_R"], TOE_TIP_OFFSET))
ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
JOINT_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")

# The generator works in metres.
M = 0.01
HIP_OFF_M = np.array(HIP_OFFSET) * M
TOE_M = np.array(TOE_OFFSET) * M
HEEL_M = np.array(HEEL_OFFSET) * M
TIP_M = np.array(TOE_TIP_OFFSET) * M
LEG_M = (THIGH + SHANK) * M
ANKLE_M = ANKLE_HEIGHT * M


# ---------------------------------------------------------------------------------------
# Gait parameters
@dataclass(frozen=True)
class Gait:
    """Everything that shapes one walk (angles in degrees, lengths in metres, times in s)."""

    step_length: float = 0.70      # ankle to ankle along the walk, steady steps
    step_time: float = 0.55        # heel strike to next heel strike
    double_support: float = 0.20   # fraction of step_time with both feet down
    steady_steps: int = 10         # steps at full speed between the start and stop steps
    step_width: float = 0.11       # between the ankle centres, across the walk
    toe_out: float = 6.0           # footprint yaw outwards
    jitter: float = 0.03           # relative step-to-step variation of length and time
    heel_strike_pitch: float = 22.0   # toes up at heel strike
    toe_off_pitch: float = 42.0    # heel up at toe-off
    heel_off: float = 0.45         # fraction of the stance time the heel is up before toe-off
    swing_lift: float = 0.02       # sole clearance over the floor mid-swing
    min_raise: float = 0.05        # the swing ankle rises at least this much
    knee_reach: float = 0.993      # stance hip-ankle distance / leg length (1 = straight knee)
    pelvis_tilt: float = 6.0       # forward tilt of the pelvis
    pelvis_turn: float = 5.0       # pelvis yaw amplitude (the swing hip goes forward)
    pelvis_drop: float = 3.5       # pelvis roll amplitude (the swing side drops)
    sway: float = 0.025            # lateral pelvis shift towards the stance foot
    spine_lean: float = 2.0        # forward flexion of Spine and Chest (each); < 0 arches back
    chest_counter: float = 0.9     # thorax counter-rotation against the pelvis turn (ratio)
    neck_pitch: float = 0.0        # head forward (stoop) at the neck
    gaze_pitch: float = 2.0        # head pitch in the world (+ = looking down)
    shoulder_forward: float = 0.0  # clavicle protraction (+ = rounded shoulders, - = pulled back)
    shoulder_raise: float = 0.0    # clavicle elevation (+ = shrug)
    arm_swing: float = 16.0        # shoulder flexion amplitude, opposite to the same-side leg
    arm_forward: float = 3.0       # mean shoulder flexion
    arm_abduction: float = 7.0     # arms away from the body
    elbow_bend: float = 18.0       # mean elbow flexion
    elbow_swing: float = 0.45      # extra elbow flexion per degree of forward arm swing
    curve_bias: float = 0.0        # mean path curvature, rad/m (+ = turning left)
    curve_wave: float = 0.0        # amplitude of a curvature wave along the path, rad/m
    curve_length: float = 8.0      # wavelength of that wave, m
    curve_phase: float = 0.0       # its phase, rad
    stand_before: float = 1.0      # standing still at the start
    stand_after: float = 1.0       # standing still at the end

    @property
    def speed(self) -> float:
        """Steady walking speed, m/s."""
        return self.step_length / self.step_time


NEUTRAL = Gait()

# Style clips: the neutral machinery with other parameters (applied over a neutral draw).
STYLES: Dict[str, dict] = {
    "old": dict(step_length=0.42, step_time=0.64, double_support=0.32, step_width=0.15,
                toe_out=10.0, heel_strike_pitch=8.0, toe_off_pitch=18.0, heel_off=0.30,
                swing_lift=0.010, min_raise=0.045, knee_reach=0.972, pelvis_tilt=12.0, pelvis_turn=2.5,
                pelvis_drop=2.0, sway=0.035, spine_lean=11.0, chest_counter=0.4,
                neck_pitch=16.0, gaze_pitch=12.0, shoulder_forward=10.0, arm_swing=7.0,
                arm_forward=10.0, arm_abduction=9.0, elbow_bend=38.0, elbow_swing=0.3),
    "proud": dict(step_length=0.80, step_time=0.56, double_support=0.18, step_width=0.10,
                  toe_out=8.0, heel_strike_pitch=26.0, toe_off_pitch=50.0, heel_off=0.50,
                  swing_lift=0.035, knee_reach=0.996, pelvis_tilt=2.0, pelvis_turn=7.0,
                  pelvis_drop=3.0, sway=0.022, spine_lean=-4.0, chest_counter=1.1,
                  neck_pitch=-4.0, gaze_pitch=-10.0, shoulder_forward=-10.0,
                  shoulder_raise=3.0, arm_swing=30.0, arm_forward=4.0, arm_abduction=12.0,
                  elbow_bend=12.0, elbow_swing=0.25),
    "tired": dict(step_length=0.48, step_time=0.70, double_support=0.28, step_width=0.12,
                  toe_out=7.0, heel_strike_pitch=6.0, toe_off_pitch=16.0, heel_off=0.28,
                  swing_lift=0.004, min_raise=0.04, knee_reach=0.982, pelvis_tilt=9.0, pelvis_turn=3.0,
                  pelvis_drop=4.5, sway=0.040, spine_lean=8.0, chest_counter=0.5,
                  neck_pitch=18.0, gaze_pitch=32.0, shoulder_forward=8.0,
                  shoulder_raise=-3.0, arm_swing=9.0, arm_forward=0.0, arm_abduction=4.0,
                  elbow_bend=8.0, elbow_swing=0.2),
}


def draw_neutral(rng: np.random.Generator, duration: float) -> Gait:
    """A random neutral walker: speed, cadence, stride, arm swing and posture vary."""
    speed = rng.uniform(1.05, 1.45)
    step_time = 0.55 * (1.25 / speed) ** 0.45 * rng.uniform(0.95, 1.05)
    step_length = speed * step_time
    g = replace(
        NEUTRAL,
        step_length=step_length, step_time=step_time,
        double_support=rng.uniform(0.17, 0.23),
        step_width=rng.uniform(0.08, 0.14), toe_out=rng.uniform(3.0, 10.0),
        heel_strike_pitch=rng.uniform(18.0, 26.0) * step_length / 0.7,
        toe_off_pitch=rng.uniform(38.0, 48.0) * step_length / 0.7,
        swing_lift=rng.uniform(0.015, 0.03),
        knee_reach=rng.uniform(0.99, 0.996),
        pelvis_tilt=rng.uniform(3.0, 9.0), pelvis_turn=rng.uniform(3.5, 6.5),
        pelvis_drop=rng.uniform(2.5, 4.5), sway=rng.uniform(0.018, 0.03),
        spine_lean=rng.uniform(-0.5, 4.0), chest_counter=rng.uniform(0.7, 1.1),
        neck_pitch=rng.uniform(-2.0, 5.0), gaze_pitch=rng.uniform(-3.0, 8.0),
        shoulder_forward=rng.uniform(-4.0, 5.0), shoulder_raise=rng.uniform(-2.0, 2.0),
        arm_swing=rng.uniform(11.0, 22.0), arm_forward=rng.uniform(0.0, 6.0),
        arm_abduction=rng.uniform(5.0, 10.0), elbow_bend=rng.uniform(10.0, 22.0),
        elbow_swing=rng.uniform(0.3, 0.6),
        stand_before=rng.uniform(1.0, 1.5), stand_after=rng.uniform(0.8, 1.4))
    if rng.uniform() < 0.75:       # most walks follow a gently curving path
        g = replace(g, curve_bias=rng.uniform(-0.1, 0.1), curve_wave=rng.uniform(0.03, 0.15),
                    curve_length=rng.uniform(6.0, 12.0), curve_phase=rng.uniform(0, 2 * np.pi))
    return replace(g, steady_steps=steady_steps_for(g, duration))


def draw_style(rng: np.random.Generator, style: str, duration: float) -> Gait:
    """A walker in a style: the style's parameters with a little individual variation."""
    base = replace(NEUTRAL, **STYLES[style])
    scaled = {}
    for name in ("step_length", "step_time", "arm_swing", "spine_lean", "gaze_pitch",
                 "neck_pitch", "elbow_bend", "pelvis_turn", "sway"):
        scaled[name] = getattr(base, name) * rng.uniform(0.94, 1.06)
    g = replace(base, **scaled, stand_before=rng.uniform(1.0, 1.3),
                stand_after=rng.uniform(0.8, 1.2))
    return replace(g, steady_steps=steady_steps_for(g, duration))


def steady_steps_for(g: Gait, duration: float) -> int:
    """Number of steady steps that makes a walk last about `duration` seconds."""
    fixed = g.stand_before + g.stand_after + 0.4 + 4 * g.step_time * 1.1
    return max(4, int(round((duration - fixed) / g.step_time)))


# ---------------------------------------------------------------------------------------
# Rotations (float64, vectorised over frames)
def rot_x(a) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1),
                     np.stack([z, s, c], -1)], -2)


def rot_y(a) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1),
                     np.stack([-s, z, c], -1)], -2)


def rot_z(a) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1),
                     np.stack([z, z, o], -1)], -2)


def mul(*ms: np.ndarray) -> np.ndarray:
    out = ms[0]
    for m in ms[1:]:
        out = out @ m
    return out


def apply(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors: r (..., 3, 3), v (..., 3) or (3,)."""
    return np.einsum("...ij,...j->...i", r, np.broadcast_to(v, r.shape[:-1]))


def euler_zxy(r: np.ndarray) -> np.ndarray:
    """Angles (z, x, y) in degrees with r = Rz(z) Rx(x) Ry(y), unwrapped over frames."""
    x = np.arcsin(np.clip(r[..., 2, 1], -1.0, 1.0))
    y = np.arctan2(-r[..., 2, 0], r[..., 2, 2])
    z = np.arctan2(-r[..., 0, 1], r[..., 1, 1])
    ang = np.stack([z, x, y], -1)
    return np.degrees(np.unwrap(ang, axis=0))


def deg(a):
    return np.radians(a)


# ---------------------------------------------------------------------------------------
# Interpolation helpers
def smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def pchip(xk: Sequence[float], yk: Sequence[float], x: np.ndarray) -> np.ndarray:
    """Monotone cubic (Fritsch-Carlson) through (xk, yk), flat at both ends, clamped outside."""
    xk = np.asarray(xk, dtype=np.float64)
    yk = np.asarray(yk, dtype=np.float64)
    h = np.diff(xk)
    if np.any(h <= 0):
        raise ValueError("pchip: knots must increase")
    delta = np.diff(yk) / h
    d = np.zeros_like(yk)
    for i in range(1, len(xk) - 1):
        if delta[i - 1] * delta[i] > 0:
            w1 = 2 * h[i] + h[i - 1]
            w2 = h[i] + 2 * h[i - 1]
            d[i] = (w1 + w2) / (w1 / delta[i - 1] + w2 / delta[i])
    x = np.clip(np.asarray(x, dtype=np.float64), xk[0], xk[-1])
    i = np.clip(np.searchsorted(xk, x, side="right") - 1, 0, len(xk) - 2)
    t = (x - xk[i]) / h[i]
    h00 = (1 + 2 * t) * (1 - t) ** 2
    h10 = t * (1 - t) ** 2
    h01 = t * t * (3 - 2 * t)
    h11 = t * t * (t - 1)
    return h00 * yk[i] + h10 * h[i] * d[i] + h01 * yk[i + 1] + h11 * h[i] * d[i + 1]


def hermite(p0, v0, p1, v1, u, dur):
    """Cubic Hermite from p0 (velocity v0) to p1 (velocity v1) over dur seconds; u in [0, 1]."""
    u = np.asarray(u)[..., None]
    h00 = (1 + 2 * u) * (1 - u) ** 2
    h10 = u * (1 - u) ** 2
    h01 = u * u * (3 - 2 * u)
    h11 = u * u * (u - 1)
    return h00 * p0 + h10 * dur * v0 + h01 * p1 + h11 * dur * v1


def gaussian(x: np.ndarray, sigma_frames: float) -> np.ndarray:
    """Gaussian smoothing along axis 0 with edge padding."""
    r = int(3 * sigma_frames + 0.5)
    if r < 1:
        return x.copy()
    k = np.arange(-r, r + 1)
    w = np.exp(-0.5 * (k / sigma_frames) ** 2)
    w /= w.sum()
    idx = np.clip(np.arange(len(x))[:, None] + k[None, :], 0, len(x) - 1)
    return (x[idx] * w).sum(1)


def min_filter(x: np.ndarray, radius: int) -> np.ndarray:
    idx = np.clip(np.arange(len(x))[:, None] + np.arange(-radius, radius + 1)[None, :],
                  0, len(x) - 1)
    return x[idx].min(1)


# ---------------------------------------------------------------------------------------
# The walking path: arc length s -> ground point and heading
class WalkPath:
    """A ground curve by its curvature: kappa(s) = bias + wave * sin(2 pi s / length + phase),
    faded in after the first metre (the first steps go straight). Heading psi(s) has
    forward = (sin psi, 0, cos psi); the left normal is (cos psi, 0, -sin psi)."""

    def __init__(self, g: Gait, s_max: float, ds: float = 0.005):
        self.s = np.arange(-3.0, s_max + 3.0, ds)
        fade = smoothstep((self.s - 0.8) / 1.5)
        kappa = fade * (g.curve_bias + g.curve_wave *
                        np.sin(2 * np.pi * self.s / g.curve_length + g.curve_phase))
        psi = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * ds)])
        psi -= np.interp(0.0, self.s, psi)
        fx, fz = np.sin(psi), np.cos(psi)
        x = np.concatenate([[0.0], np.cumsum(0.5 * (fx[1:] + fx[:-1]) * ds)])
        z = np.concatenate([[0.0], np.cumsum(0.5 * (fz[1:] + fz[:-1]) * ds)])
        self.psi, self.x, self.z = psi, x - np.interp(0.0, self.s, x), z - np.interp(0.0, self.s, z)

    def heading(self, s) -> np.ndarray:
        return np.interp(s, self.s, self.psi)

    def point(self, s, lateral) -> np.ndarray:
        """World ground points (..., 3) at arc length s, `lateral` metres to the left."""
        psi = self.heading(s)
        x = np.interp(s, self.s, self.x) + lateral * np.cos(psi)
        z = np.interp(s, self.s, self.z) - lateral * np.sin(psi)
        return np.stack([x, np.zeros_like(x), z], -1)


def bend_plan(plan: "Plan", path: WalkPath) -> None:
    """Move the footprints from path coordinates (lateral, -, s) onto the curved path."""
    for side in plan.feet:
        for st in side:
            lat, s = float(st.ankle[0]), float(st.ankle[2])
            p = path.point(np.array(s), np.array(lat))
            st.ankle = np.array([float(p[0]), ANKLE_M, float(p[2])])
            st.yaw = float(st.yaw + path.heading(s))


# ---------------------------------------------------------------------------------------
# Step plan and feet
@dataclass
class Stance:
    """One foot on the ground: footprint (flat ankle position, yaw) and its event times."""

    ankle: np.ndarray          # (3,) ankle with the foot flat, metres, walk frame
    yaw: float                 # radians
    strike: Optional[float]    # heel strike time (None: down from the start)
    flat: Optional[float]      # foot flat after the heel roll
    heel_off: Optional[float]  # heel starts to rise (None: stays flat to the end)
    toe_off: Optional[float]   # leaves the ground (None: stays down)
    strike_pitch: float = 0.0  # radians, toes up (negative pitch) at strike
    off_pitch: float = 0.0     # radians, heel up at toe-off


@dataclass
class Plan:
    feet: Tuple[List[Stance], List[Stance]]   # per side (0 = left, 1 = right)
    strikes: List[Tuple[float, int, float]]   # (time, side, pelvis forward position)
    first_lift: float
    last_strike: float
    end_time: float
    first_side: int


def plan_steps(g: Gait, rng: np.random.Generator) -> Plan:
    """Footprints and event times of a walk along +Z, from standing to standing."""
    first = int(rng.integers(0, 2))           # side of the first swinging foot
    n_steady = g.steady_steps
    # step lengths relative to the steady length: start, build-up, steady, slow-down, close
    rel = [0.6, 0.85] + [1.0] * n_steady + [0.75, 0.35]
    rel_time = [1.0, 1.0] + [1.0] * n_steady + [1.05, 1.1]
    n = len(rel)
    half_w = 0.5 * g.step_width
    side_x = (half_w, -half_w)                # left foot at +X
    toe_out = deg(g.toe_out)
    yaw_of = (toe_out, -toe_out)              # left toes turn out to +X (positive yaw)

    lateral = [side_x[0] + rng.normal(0, 0.004), side_x[1] + rng.normal(0, 0.004)]
    forward = [0.0, 0.0]                      # forward position of each foot
    feet: Tuple[List[Stance], List[Stance]] = ([], [])
    for s in (0, 1):
        feet[s].append(Stance(np.array([lateral[s], ANKLE_M, 0.0]), yaw_of[s],
                              None, None, None, None))
    t = g.stand_before
    first_lift = t
    strikes = []
    side = first
    pelvis_fwd = 0.0
    for k in range(n):
        jit = 1.0 + g.jitter * float(np.clip(rng.normal(), -2, 2)) if 0 < k < n - 1 else 1.0
        jit_t = 1.0 + g.jitter * 0.7 * float(np.clip(rng.normal(), -2, 2)) if 0 < k < n - 1 else 1.0
        step_time = g.step_time * rel_time[k] * jit_t
        swing = step_time * (1.0 - g.double_support)
        ds = step_time * g.double_support
        other = 1 - side
        if k == n - 1:
            target = forward[other]           # closing step: beside the other foot
        elif k == n - 2:
            target = forward[other] + g.step_length * rel[k]
        else:
            target = forward[other] + g.step_length * rel[k] * jit
        lift, land = t, t + swing
        # the swinging foot's current stance ends at `lift`
        cur = feet[side][-1]
        stance_len = lift - (cur.flat if cur.flat is not None else 0.0)
        ratio_from = min(1.0, max(0.3, (target - forward[side]) / g.step_length))
        heel_off_time = g.heel_off * (step_time * (1 + g.double_support))
        cur.heel_off = lift - min(heel_off_time * (0.6 + 0.4 * ratio_from), 0.8 * stance_len)
        cur.toe_off = lift
        cur.off_pitch = deg(g.toe_off_pitch) * ratio_from
        if k == n - 1:
            cur.off_pitch *= 0.6
        lat = side_x[side] + rng.normal(0, 0.006)
        roll = min(0.12, 0.2 * step_time)
        strike_scale = min(1.0, max(0.25, abs(target - forward[side]) / g.step_length))
        feet[side].append(Stance(np.array([lat, ANKLE_M, target]), yaw_of[side],
                                 land, land + roll, None, None,
                                 strike_pitch=deg(g.heel_strike_pitch) * strike_scale))
        forward[side] = target
        pelvis_fwd = 0.5 * (forward[0] + forward[1])
        strikes.append((land, side, pelvis_fwd))
        t = land + ds
        side = other
    last_strike = strikes[-1][0]
    end_time = last_strike + 0.35 + g.stand_after
    return Plan(feet, strikes, first_lift, last_strike, end_time, first)


def foot_pose(st: Stance, t: np.ndarray):
    """Ankle position and foot pitch of a stance foot at times t (all inside the stance)."""
    n = len(t)
    pitch = np.zeros(n)
    ankle = np.tile(st.ankle, (n, 1))
    ry = rot_y(np.full(n, st.yaw))
    if st.strike is not None:
        m = t < st.flat
        u = np.clip((t[m] - st.strike) / (st.flat - st.strike), 0.0, 1.0)
        pitch[m] = -st.strike_pitch * (1.0 - u) ** 2
    if st.heel_off is not None:
        m = t > st.heel_off
        u = np.clip((t[m] - st.heel_off) / (st.toe_off - st.heel_off), 0.0, 1.0)
        pitch[m] = st.off_pitch * u * u
    rf = ry @ rot_x(pitch)
    heel_pt = st.ankle + apply(ry[:1], HEEL_M)[0]
    ball_pt = st.ankle + apply(ry[:1], TOE_M)[0]
    down = pitch < 0
    ankle[down] = heel_pt - apply(rf[down], HEEL_M)
    up = pitch > 0
    ankle[up] = ball_pt - apply(rf[up], TOE_M)
    return ankle, pitch


def foot_track(stances: List[Stance], t: np.ndarray, swing_lift: float, min_raise: float):
    """Ankle (F, 3), foot pitch (F,), yaw (F,), toe bend (F,) and contact flags (F,) of one foot."""
    n = len(t)
    ankle = np.zeros((n, 3))
    pitch = np.zeros(n)
    yaw = np.zeros(n)
    bend = np.zeros(n)
    contact = np.zeros(n, dtype=bool)
    for i, st in enumerate(stances):
        start = st.strike if st.strike is not None else -1e9
        end = st.toe_off if st.toe_off is not None else 1e9
        m = (t >= start) & (t <= end)
        if m.any():
            a, p = foot_pose(st, t[m])
            ankle[m], pitch[m], yaw[m] = a, p, st.yaw
            bend[m] = np.maximum(p, 0.0)           # toes stay flat on the ground
            contact[m] = True
        if st.toe_off is None:
            continue
        nxt = stances[i + 1]
        dur = nxt.strike - st.toe_off
        m = (t > st.toe_off) & (t < nxt.strike)
        if not m.any():
            continue
        u = (t[m] - st.toe_off) / dur
        eps = 1e-3
        a1, _ = foot_pose(st, np.array([st.toe_off - eps, st.toe_off]))
        v0 = (a1[1] - a1[0]) / eps
        a_start = a1[1]
        a_end, _ = foot_pose(nxt, np.array([nxt.strike]))
        v1 = np.array([0.0, -0.1, 0.2])
        path = hermite(a_start, v0, a_end[0], v1, u, dur)
        # pitch: from heel-up at toe-off to toes-up at strike, through level
        rate0 = 0.5 * st.off_pitch / max(st.toe_off - st.heel_off, 1e-3)
        p_sw = hermite(np.array([st.off_pitch]), np.array([rate0]),
                       np.array([-nxt.strike_pitch]), np.array([0.0]), u, dur)[:, 0]
        b_sw = st.off_pitch * (1.0 - smoothstep(u / 0.35))
        yaw_sw = st.yaw + (nxt.yaw - st.yaw) * smoothstep(u)
        # lift the ankle just enough that the sole clears the floor by swing_lift mid-swing
        low = sole_height(path, yaw_sw, p_sw, b_sw)
        shape = np.sin(np.pi * u) ** 2
        want = swing_lift * np.sin(np.pi * u)
        inner = (u > 0.08) & (u < 0.92)
        need = max(np.max((want - low)[inner] / shape[inner]) if inner.any() else 0.0, 0.0)
        # and always raise the ankle visibly (a short first or closing step too)
        peak = np.max(path[:, 1] + need * shape) - ANKLE_M
        need += max(min_raise - peak, 0.0)
        path[:, 1] += need * shape
        ankle[m], pitch[m], yaw[m], bend[m] = path, p_sw, yaw_sw, b_sw
    return ankle, pitch, yaw, bend, contact


def sole_height(ankle: np.ndarray, yaw: np.ndarray, pitch: np.ndarray,
                bend: np.ndarray) -> np.ndarray:
    """Lowest point of the sole (heel, ball, toe tip) for ankle poses (F,)."""
    rf = rot_y(yaw) @ rot_x(pitch)
    heel = ankle + apply(rf, HEEL_M)
    ball = ankle + apply(rf, TOE_M)
    ball_sole = ball + apply(rf, np.array([0.0, -(ANKLE_M + TOE_M[1]), 0.0]))
    tip = ball + apply(rf @ rot_x(-bend), TIP_M)
    return np.minimum(np.minimum(heel[:, 1], ball_sole[:, 1]), tip[:, 1])


# ---------------------------------------------------------------------------------------
# Legs
def two_bone_ik(hip: np.ndarray, ankle: np.ndarray, pole: np.ndarray, l1: float, l2: float):
    """World rotations (F, 3, 3) of thigh and shank whose rest direction is -Y and rest
    forward +Z, so the chain hip -> knee -> ankle reaches `ankle` with the knee towards pole."""
    d_vec = ankle - hip
    d = np.linalg.norm(d_vec, axis=1)
    reach = l1 + l2
    if np.any(d > reach * (1 + 1e-9)):
        raise ValueError(f"leg cannot reach: {d.max():.4f} m > {reach:.4f} m")
    d = np.clip(d, abs(l1 - l2) + 1e-6, reach * (1 - 1e-9))
    u = d_vec / d[:, None]
    cos_a = (l1 * l1 + d * d - l2 * l2) / (2 * l1 * d)
    a = np.arccos(np.clip(cos_a, -1, 1))
    side = np.cross(u, pole)
    side /= np.linalg.norm(side, axis=1, keepdims=True)    # hinge axis (-X at rest)
    fwd = np.cross(side, u)                                 # in the leg plane, towards pole
    knee = hip + l1 * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * fwd)
    out = []
    for top, bottom in ((hip, knee), (knee, ankle)):
        b = bottom - top
        b /= np.linalg.norm(b, axis=1, keepdims=True)
        f = np.cross(side, b)
        # rest frame columns: b0 = (0,-1,0), f0 = (0,0,1), s0 = b0 x f0 = (-1,0,0)
        # R maps b0->b, f0->f, s0->side:  R = [b f side] [b0 f0 s0]^T
        rest = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])  # rows b0, f0, s0
        world = np.stack([b, f, side], -1)      # columns
        out.append(world @ rest)
    return out[0], out[1], knee


# ---------------------------------------------------------------------------------------
# The walk
@dataclass
class Walk:
    """Result of synthesise(): BVH channel values plus diagnostics (all per frame)."""

    values: np.ndarray            # (F, 66) BVH channels, centimetres and degrees
    contacts: np.ndarray          # (F, 2) left/right foot on the ground
    gait: Gait
    frame_time: float = FRAME_TIME


def synthesise(g: Gait, seed: int) -> Walk:
    """One walk from standing to standing, as BVH channel values."""
    rng = np.random.default_rng(seed)
    plan = plan_steps(g, rng)
    path = WalkPath(g, plan.strikes[-1][2])
    bend_plan(plan, path)
    n = int(math.ceil(plan.end_time / FRAME_TIME)) + 1
    t = np.arange(n) * FRAME_TIME
    tracks = [foot_track(plan.feet[s], t, g.swing_lift, g.min_raise) for s in (0, 1)]
    contact = np.stack([tracks[0][4], tracks[1][4]], 1)

    # gait phase: 0 at a left heel strike, pi at a right one (linear between strikes)
    strike_t = [s[0] for s in plan.strikes]
    phase0 = 0.0 if plan.strikes[0][1] == 0 else math.pi
    phases = [phase0 + math.pi * i for i in range(len(strike_t))]
    knots_t = [plan.first_lift - 0.45, plan.first_lift - 0.05] + strike_t
    knots_p = [phases[0] - math.pi, phases[0] - 0.55 * math.pi] + phases
    theta = np.interp(t, knots_t, knots_p)
    # envelopes: lateral sway is full from the weight shift on; the swinging parts build up
    a_sway = np.interp(t, [plan.first_lift - 0.45, plan.first_lift - 0.1,
                           plan.last_strike - 0.2, plan.last_strike + 0.35], [0, 1, 1, 0])
    a_sway = smoothstep(a_sway)
    s2 = strike_t[min(2, len(strike_t) - 1)]
    a_osc = np.interp(t, [plan.first_lift - 0.2, s2, strike_t[-3], plan.last_strike + 0.3],
                      [0, 1, 1, 0])
    a_osc = smoothstep(a_osc)

    # pelvis forward: through the feet midpoints at every heel strike
    # (a small forward weight shift before the first step; the closing step lands while
    # the pelvis still drifts over the feet)
    fk_t = ([0.0, plan.first_lift - 0.4, plan.first_lift] + strike_t[:-1] +
            [plan.last_strike, plan.last_strike + 0.4, plan.end_time])
    end_z = plan.strikes[-1][2]
    fk_z = ([0.0, 0.0, 0.025] + [s[2] for s in plan.strikes[:-1]] +
            [end_z - 0.025, end_z, end_z])
    z = pchip(fk_t, fk_z, t)
    x = a_sway * g.sway * np.sin(theta)
    ground = path.point(z, x)                 # the pelvis over the curved path
    heading_t = path.heading(z)

    # pelvis orientation (walk frame)
    turn = -deg(g.pelvis_turn) * a_osc * np.cos(theta)          # left hip forward at left strike
    drop = deg(g.pelvis_drop) * a_osc * np.sin(theta)           # swing side drops
    tilt = np.full(n, deg(g.pelvis_tilt))
    r_pelvis = mul(rot_y(heading_t + turn), rot_z(drop), rot_x(tilt))

    # pelvis height: the highest the legs allow, with the stance knee a little bent
    hips_xz = ground
    ymax = np.full(n, np.inf)
    reach = LEG_M * g.knee_reach
    for s, sign in ((0, 1.0), (1, -1.0)):
        off = apply(r_pelvis, HIP_OFF_M * np.array([sign, 1.0, 1.0]))
        hip_h = hips_xz + off
        ank = tracks[s][0]
        dh2 = (ank[:, 0] - hip_h[:, 0]) ** 2 + (ank[:, 2] - hip_h[:, 2]) ** 2
        # stance legs use the style's reach (nearly straight when standing still);
        # a swinging leg may straighten fully
        r = np.where(tracks[s][4], reach + (LEG_M * 0.997 - reach) * (1.0 - a_osc),
                     LEG_M * 0.998)
        if np.any(dh2 >= r * r):
            raise ValueError("step too long for the leg")
        ymax = np.minimum(ymax, ank[:, 1] + np.sqrt(r * r - dh2) - off[:, 1])
    y = gaussian(min_filter(ymax, 4), 1.6)
    y = np.minimum(y, ymax)
    hips = ground + np.stack([np.zeros(n), y, np.zeros(n)], 1)

    # legs
    leg_rot = {}
    ankles = {}
    for s, sign, names in ((0, 1.0, ("UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L")),
                           (1, -1.0, ("UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R"))):
        ank, pitch, yaw, bend, _ = tracks[s]
        hip = hips + apply(r_pelvis, HIP_OFF_M * np.array([sign, 1.0, 1.0]))
        foot_fwd = np.stack([np.sin(yaw), np.zeros(n), np.cos(yaw)], 1)
        pelvis_fwd = apply(r_pelvis, np.array([0.0, 0.0, 1.0]))
        pelvis_fwd[:, 1] = 0.0
        pole = foot_fwd + pelvis_fwd
        pole /= np.linalg.norm(pole, axis=1, keepdims=True)
        r_thigh, r_shank, _ = two_bone_ik(hip, ank, pole, THIGH * M, SHANK * M)
        r_foot = rot_y(yaw) @ rot_x(pitch)
        leg_rot[names[0]] = np.swapaxes(r_pelvis, -1, -2) @ r_thigh
        leg_rot[names[1]] = np.swapaxes(r_thigh, -1, -2) @ r_shank
        leg_rot[names[2]] = np.swapaxes(r_shank, -1, -2) @ r_foot
        leg_rot[names[3]] = rot_x(-bend)
        ankles[s] = ank

    # spine and head
    counter = -turn * g.chest_counter
    roll_back = -drop * 0.6
    lean = deg(g.spine_lean)
    twist = 0.5 * (counter - turn)          # thorax yaw relative to the pelvis, half each
    bend = np.full(n, lean - 0.5 * deg(g.pelvis_tilt))
    r_spine = mul(rot_y(twist), rot_z(roll_back * 0.5), rot_x(bend))
    r_chest = mul(rot_y(twist), rot_z(roll_back * 0.5), rot_x(bend))
    # breathing
    breath = deg(0.6) * np.sin(2 * np.pi * t / 3.7 + rng.uniform(0, 6.28))
    r_chest = r_chest @ rot_x(-breath)
    r_chest_world = r_pelvis @ r_spine @ r_chest
    r_neck = rot_x(np.full(n, deg(g.neck_pitch)))
    r_neck_world = r_chest_world @ r_neck
    # the head keeps its gaze: facing the walk direction, pitched by gaze_pitch (+ bob)
    nod = deg(1.0) * a_osc * np.cos(2 * theta)
    r_head_world = rot_y(heading_t) @ rot_x(deg(g.gaze_pitch) + nod)
    r_head = np.swapaxes(r_neck_world, -1, -2) @ r_head_world
    # split the head correction between neck and head (less stiff)
    neck_extra = euler_zxy(r_head) * 0.35
    r_neck = r_neck @ mul(rot_z(deg(neck_extra[:, 0])), rot_x(deg(neck_extra[:, 1])),
                          rot_y(deg(neck_extra[:, 2])))
    r_neck_world = r_chest_world @ r_neck
    r_head = np.swapaxes(r_neck_world, -1, -2) @ r_head_world

    # arms: swing opposite to the same-side leg (left arm forward at right heel strike)
    rot = {}
    for s, sign, names in ((0, 1.0, ("Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L")),
                           (1, -1.0, ("Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R"))):
        phase_sign = -1.0 if s == 0 else 1.0
        swing = deg(g.arm_swing) * a_osc * phase_sign * np.cos(theta)
        # slight lag of the arm behind the legs
        swing = np.interp(t - 0.05, t, swing)
        flex = deg(g.arm_forward) + swing
        # clavicle: protraction (rotate about Y towards the front), elevation (about Z)
        r_sh = mul(rot_y(np.full(n, -sign * deg(g.shoulder_forward) * 0.5)),
                   rot_z(np.full(n, sign * deg(g.shoulder_raise))))
        lower = deg(90.0 - g.arm_abduction)
        r_ua = rot_x(-flex) @ rot_z(np.full(n, -sign * lower))
        # undo the clavicle protraction's effect on the arm direction partly
        r_ua = rot_y(np.full(n, sign * deg(g.shoulder_forward) * 0.3)) @ r_ua
        elbow = deg(g.elbow_bend) + g.elbow_swing * np.maximum(swing, 0.0)
        r_la = rot_y(-sign * elbow)
        r_hand = rot_y(np.full(n, -sign * deg(8.0)))
        rot[names[0]], rot[names[1]], rot[names[2]], rot[names[3]] = r_sh, r_ua, r_la, r_hand

    rot.update(leg_rot)
    rot["Spine"], rot["Chest"], rot["Neck"], rot["Head"] = r_spine, r_chest, r_neck, r_head

    # place the walk in the world: a random heading and start point
    heading = rng.uniform(-np.pi, np.pi)
    start = rng.uniform(-1.5, 1.5, size=2)
    r_world = rot_y(np.full(n, heading))
    hips_world = apply(r_world, hips)
    hips_world[:, 0] += start[0]
    hips_world[:, 2] += start[1]
    rot["Hips"] = r_world @ r_pelvis

    cols = [hips_world / M]
    for name in JOINTS:
        cols.append(euler_zxy(rot[name]))
    values = np.concatenate(cols, 1)
    return Walk(values=values, contacts=contact, gait=g)


# ---------------------------------------------------------------------------------------
# Forward kinematics (for checks) and writing
def local_matrices(values: np.ndarray) -> np.ndarray:
    """(F, 21, 3, 3) local rotations from the channel values (ZXY degrees)."""
    n = values.shape[0]
    out = np.zeros((n, len(JOINTS), 3, 3))
    for j in range(len(JOINTS)):
        c = 3 + 3 * j
        z, x, y = (np.radians(values[:, c + i]) for i in range(3))
        out[:, j] = rot_z(z) @ rot_x(x) @ rot_y(y)
    return out


def forward_kinematics(values: np.ndarray, end_sites: bool = False) -> np.ndarray:
    """World joint positions (F, 21[+5], 3) in centimetres from channel values."""
    loc = local_matrices(values)
    n = values.shape[0]
    world_r = np.zeros_like(loc)
    pos = np.zeros((n, len(JOINTS), 3))
    for j, p in enumerate(PARENTS):
        if p < 0:
            world_r[:, j] = loc[:, j]
            pos[:, j] = values[:, 0:3]
        else:
            world_r[:, j] = world_r[:, p] @ loc[:, j]
            pos[:, j] = pos[:, p] + apply(world_r[:, p], OFFSETS_CM[j])
    if not end_sites:
        return pos
    ends = [pos[:, p] + apply(world_r[:, p], np.array(off)) for p, off in END_SITES]
    return np.concatenate([pos, np.stack(ends, 1)], 1)


def to_motion(walk: Walk):
    """The walk as a locostyle.bvh.Motion (float32 values rounded to the file precision)."""
    from locostyle import bvh

    channels = [ROOT_CHANNELS] + [JOINT_CHANNELS] * (len(JOINTS) - 1)
    return bvh.Motion.from_arrays(
        list(JOINTS), np.array(PARENTS, dtype=np.int32), OFFSETS_CM.astype(np.float32),
        channels, FRAME_TIME, np.round(walk.values, PRECISION).astype(np.float32),
        end_site_parents=np.array([p for p, _ in END_SITES], dtype=np.int32),
        end_site_offsets=np.array([o for _, o in END_SITES], dtype=np.float32))


def write_walk(path: Path, walk: Walk) -> None:
    """Write one walk as BVH through locostyle.bvh.write (atomic)."""
    from locostyle import bvh

    bvh.write(str(path), to_motion(walk), precision=PRECISION)


# ---------------------------------------------------------------------------------------
# The bundled set
@dataclass(frozen=True)
class ClipSpec:
    name: str        # file name
    style: str       # "normal" or a key of STYLES
    seed: int        # seed of the walk's own random draws
    gait: Gait


def sample_set(seed: int = DEFAULT_SEED, neutral: int = DEFAULT_NEUTRAL,
               examples: int = DEFAULT_EXAMPLES) -> List[ClipSpec]:
    """The list of clips the generator writes (deterministic for the arguments)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(neutral):
        duration = rng.uniform(8.0, 12.0)
        g = draw_neutral(rng, duration)
        out.append(ClipSpec(f"{FILE_PREFIX}_walk_normal_{i + 1:03d}.bvh", "normal",
                            int(rng.integers(0, 2**31 - 1)), g))
    for style in STYLES:
        for i in range(examples):
            duration = rng.uniform(8.0, 10.0)
            g = draw_style(rng, style, duration)
            out.append(ClipSpec(f"{FILE_PREFIX}_walk_{style}_{i + 1:03d}.bvh", style,
                                int(rng.integers(0, 2**31 - 1)), g))
    return out


def generate(out_dir: Path, seed: int = DEFAULT_SEED, neutral: int = DEFAULT_NEUTRAL,
             examples: int = DEFAULT_EXAMPLES, verbose: bool = True) -> List[Path]:
    """Write the sample set into out_dir; returns the paths written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for spec in sample_set(seed, neutral, examples):
        walk = synthesise(spec.gait, spec.seed)
        path = out_dir / spec.name
        write_walk(path, walk)
        paths.append(path)
        if verbose:
            print(f"  {path.name}: {spec.style}, {walk.values.shape[0] / FPS:.1f} s, "
                  f"{spec.gait.speed:.2f} m/s, step {spec.gait.step_length:.2f} m")
    return paths


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=ROOT / "samples" / "bvh",
                    help="output folder (default: samples/bvh)")
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED)
    ap.add_argument("--neutral", type=int, default=DEFAULT_NEUTRAL,
                    help="number of neutral walks")
    ap.add_argument("--examples", type=int, default=DEFAULT_EXAMPLES,
                    help="example clips per style")
    ap.add_argument("-q", "--quiet", action="store_true")
    args = ap.parse_args(argv)
    paths = generate(args.out, args.seed, args.neutral, args.examples, not args.quiet)
    if not args.quiet:
        total = sum(p.stat().st_size for p in paths)
        print(f"wrote {len(paths)} BVH files to {args.out} ({total / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
