"""Batched rotation helpers (numpy) for the Blender layer's space conversions."""
from __future__ import annotations

import numpy as np

from ..rotations import quaternions_to_matrices  # noqa: F401  (re-exported)


def axis_rotations(axis: str, degrees: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices about 'X', 'Y' or 'Z' by ``degrees``."""
    a = np.radians(np.asarray(degrees, dtype=np.float64))
    c, s = np.cos(a), np.sin(a)
    m = np.zeros(a.shape + (3, 3))
    i = "XYZ".index(axis)
    j, k = (i + 1) % 3, (i + 2) % 3
    m[..., i, i] = 1.0
    m[..., j, j] = c
    m[..., k, k] = c
    m[..., j, k] = -s
    m[..., k, j] = s
    return m


def matrices_to_quaternions(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices to (..., 4) unit quaternions (w, x, y, z)."""
    m = np.asarray(m, dtype=np.float64)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    q = np.empty((len(m), 4))
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    cases = np.stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1).argmax(axis=1)
    for case in range(4):
        sel = cases == case
        if not sel.any():
            continue
        r = m[sel]
        if case == 0:
            s = np.sqrt(np.maximum(tr[sel] + 1.0, 1e-300)) * 2.0
            q[sel] = np.stack([0.25 * s, (r[:, 2, 1] - r[:, 1, 2]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s,
                               (r[:, 1, 0] - r[:, 0, 1]) / s], axis=1)
        else:
            i = case - 1
            j, k = (i + 1) % 3, (i + 2) % 3
            s = np.sqrt(np.maximum(1.0 + r[:, i, i] - r[:, j, j] - r[:, k, k], 1e-300)) * 2.0
            out = np.empty((len(r), 4))
            out[:, 0] = (r[:, k, j] - r[:, j, k]) / s
            out[:, 1 + i] = 0.25 * s
            out[:, 1 + j] = (r[:, j, i] + r[:, i, j]) / s
            out[:, 1 + k] = (r[:, k, i] + r[:, i, k]) / s
            q[sel] = out
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q.reshape(shape + (4,))


def invert_rigid(m: np.ndarray) -> np.ndarray:
    """Inverse of (..., 4, 4) rigid (rotation + translation, possibly uniformly scaled) matrices."""
    m = np.asarray(m, dtype=np.float64)
    out = np.zeros_like(m)
    r = m[..., :3, :3]
    scale2 = np.sum(r[..., :, 0] ** 2, axis=-1)[..., None, None]
    rt = np.swapaxes(r, -1, -2) / scale2
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, m[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) quaternions (w, x, y, z), broadcasting."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def compose_axis_rotations(axes: str, degrees: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions of R = R_axes[0] R_axes[1] ... for ``degrees`` (..., len(axes)):
    any leading shape (frames, or frames x joints) is converted in one vectorised pass."""
    degrees = np.asarray(degrees)
    lead = degrees.shape[:-1]
    half = np.radians(degrees.reshape(-1, degrees.shape[-1]), dtype=np.float64) * 0.5
    c, s = np.cos(half), np.sin(half)
    if len(axes) == 3 and len(set(axes)) == 3:
        return _compose_three_axes(axes, c, s).reshape(lead + (4,))
    w = c[:, 0].copy()
    v = np.zeros((len(half), 3))
    v[:, "XYZ".index(axes[0])] = s[:, 0]
    for k in range(1, len(axes)):
        # (w, v) * (c, s e_i) = (w c - s v_i, w s e_i + c v + s v x e_i)
        i = "XYZ".index(axes[k])
        j, l = (i + 1) % 3, (i + 2) % 3
        ck, sk = c[:, k], s[:, k]
        vi, vj, vl = v[:, i].copy(), v[:, j].copy(), v[:, l].copy()
        nw = w * ck - sk * vi
        v[:, i] = w * sk + ck * vi
        v[:, j] = ck * vj + sk * vl   # (v x e_i)_j = v_l
        v[:, l] = ck * vl - sk * vj   # (v x e_i)_l = -v_j
        w = nw
    out = np.empty((len(half), 4))
    out[:, 0] = w
    out[:, 1:] = v
    return out.reshape(lead + (4,))


def _compose_three_axes(axes: str, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """q_a q_b q_c for three distinct axes in closed form, from the cosines and sines of
    the half angles (N, 3); eps = +1 when (a, b, c) is a cyclic order of XYZ (then
    e_a x e_b = e_c), else -1."""
    a, b, k = ("XYZ".index(x) for x in axes)
    eps = 1.0 if (b - a) % 3 == 1 else -1.0
    ca, cb, cc = c[:, 0], c[:, 1], c[:, 2]
    sa, sb, sc = s[:, 0], s[:, 1], s[:, 2]
    cacb, sasb, sacb, casb = ca * cb, sa * sb, sa * cb, ca * sb
    out = np.empty((len(c), 4))
    out[:, 0] = cacb * cc - eps * sasb * sc
    out[:, 1 + a] = sacb * cc + eps * casb * sc
    out[:, 1 + b] = casb * cc - eps * sacb * sc
    out[:, 1 + k] = cacb * sc + eps * sasb * cc
    return out


def rotate_vectors(vectors: np.ndarray, matrices: np.ndarray) -> np.ndarray:
    """``matrices[g] @ vectors[..., g, :]`` for (..., G, 3) vectors and (G, 3, 3) matrices,
    written out (nine multiply-adds on whole arrays instead of a loop of tiny products)."""
    x, y, z = vectors[..., 0], vectors[..., 1], vectors[..., 2]
    out = np.empty(np.broadcast_shapes(vectors.shape, matrices.shape[:-1]))
    for i in range(3):
        out[..., i] = matrices[:, i, 0] * x + matrices[:, i, 1] * y + matrices[:, i, 2] * z
    return out


def channel_rotations_in_basis(axes: str, values: np.ndarray, columns: np.ndarray, left: np.ndarray,
                               euler: bool = True, chunk: int = 2048, dtype=np.float32) -> np.ndarray:
    """Rotation channels of G joints sharing one axis order, ``values[:, columns]``
    ((F, C) frames, ``columns`` (G, len(axes)), degrees), composed (R = R_axes[0]
    R_axes[1] ...) and conjugated into another basis per joint, ``L R L^T`` with
    ``left`` = L (G, 3, 3) orthonormal: returns Euler XYZ angles (F, G, 3), radians,
    unwrapped along the frames, or quaternions (F, G, 4) with continuous signs, as
    ``dtype`` (float32: what F-Curves store).  The arithmetic is float64, in chunks of
    frames so the temporaries stay small and are reused (on this machine first touches
    of fresh memory cost more than the arithmetic); the unwrapping and the sign
    continuity carry over from one chunk to the next."""
    n = values.shape[0]
    out = np.empty((n, columns.shape[0], 3 if euler else 4), dtype=dtype)
    prev = None  # the last frame of the previous chunk, after unwrapping
    for a in range(0, n, chunk):
        q = compose_axis_rotations(axes, values[a:a + chunk][:, columns])
        # L R L^T as quaternions: w unchanged, vector part rotated by L
        q[..., 1:] = rotate_vectors(q[..., 1:], left)
        if euler:
            part = quaternions_to_euler_xyz(q, unwrap=False)
            for axis in (0, 2):  # the Y angle lies in [-pi/2, pi/2]: never wraps
                seq = part[..., axis]
                jumps = np.diff(seq, axis=0, prepend=seq[:1] if prev is None else prev[None, :, axis])
                turns = np.round(jumps * (0.5 / np.pi))
                if turns.any():
                    seq -= np.cumsum(turns, axis=0) * (2.0 * np.pi)
        else:
            part = q
            dots = np.sum(part * np.concatenate([part[:1] if prev is None else prev[None], part[:-1]]), axis=-1)
            flips = np.cumsum(dots < 0, axis=0) % 2 == 1
            part[flips] *= -1.0
        out[a:a + chunk] = part
        prev = part[-1]
    return out


def axis_quaternions(axis: str, degrees: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions of rotations about 'X', 'Y' or 'Z' by ``degrees``."""
    return compose_axis_rotations(axis, np.asarray(degrees)[:, None])


def quaternions_to_euler_xyz(q: np.ndarray, unwrap: bool = True) -> np.ndarray:
    """(..., 4) unit quaternions to Blender 'XYZ' Euler angles (radians, R = Rz Ry Rx),
    unwrapped along axis 0 so consecutive frames stay close (unless ``unwrap`` is False)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m20 = 2 * (x * z - w * y)
    m21 = 2 * (y * z + w * x)
    m22 = 1 - 2 * (x * x + y * y)
    m10 = 2 * (x * y + w * z)
    m00 = 1 - 2 * (y * y + z * z)
    sy = np.clip(-m20, -1.0, 1.0)
    eul = np.empty(q.shape[:-1] + (3,))
    eul[..., 1] = np.arcsin(sy)
    eul[..., 0] = np.arctan2(m21, m22)
    eul[..., 2] = np.arctan2(m10, m00)
    lock = np.abs(sy) >= 1.0 - 1e-9
    if lock.any():
        m01 = 2 * (x * y - w * z)
        m11 = 1 - 2 * (x * x + z * z)
        eul[..., 0] = np.where(lock, 0.0, eul[..., 0])
        eul[..., 2] = np.where(lock, np.arctan2(-m01, m11), eul[..., 2])
    if unwrap and eul.ndim >= 2 and len(eul) > 1:
        unwrap_in_place(eul[..., 0])
        unwrap_in_place(eul[..., 2])
    return eul


def unwrap_in_place(angles: np.ndarray) -> None:
    """Remove 2*pi jumps between consecutive rows (axis 0) of ``angles``."""
    jumps = np.diff(angles, axis=0)
    turns = np.round(jumps * (0.5 / np.pi))
    if turns.any():
        angles[1:] -= np.cumsum(turns, axis=0) * (2.0 * np.pi)
