"""Foot contacts and the segmentation into primitives, on a procedural gait and real files."""
import numpy as np
import pytest

from locostyle import contacts as ct, dataset, features as fe
from locostyle import segmentation as sg
from locostyle import skeleton as sk


def procedural_walk(steps=6, dt=1 / 30, stand=20, step_frames=16, swing_frames=12,
                    stride=0.35, lift=0.10):
    """Stand, take `steps` steps (right foot first), close the feet and stand again."""
    # foot placements: the right foot leaves first; the last step closes beside the other foot
    z = {0: [0.0], 1: [0.0]}                      # 0 left, 1 right
    schedule = []                                 # (start frame, foot, from z, to z)
    t = stand
    for k in range(steps):
        foot = 1 if k % 2 == 0 else 0
        other = z[1 - foot][-1]
        target = other if k == steps - 1 else other + stride
        schedule.append((t, foot, z[foot][-1], target))
        z[foot].append(target)
        t += step_frames
    n = t + swing_frames + stand
    feet = np.zeros((n, 2, 3))
    feet[:, 0, 0], feet[:, 1, 0] = 0.1, -0.1
    feet[:, :, 1] = 0.08
    cur = [0.0, 0.0]
    for f in range(n):
        for foot in (0, 1):
            feet[f, foot, 2] = cur[foot]
        for s, foot, z0, z1 in schedule:
            if s <= f < s + swing_frames:
                u = (f - s + 1) / swing_frames
                feet[f, foot, 2] = z0 + (z1 - z0) * (3 * u * u - 2 * u * u * u)
                feet[f, foot, 1] = 0.08 + lift * np.sin(np.pi * u)
            if f == s + swing_frames - 1:
                cur[foot] = z1
    # hips follow the middle of the feet, smoothed (no motion while standing)
    mid = feet[:, :, 2].mean(axis=1)
    k = np.exp(-0.5 * (np.arange(-12, 13) / 5.0) ** 2)
    k /= k.sum()
    hip_z = np.convolve(np.pad(mid, 12, mode="edge"), k, mode="valid")
    pos = np.zeros((n, 21, 3))
    pos[:, :, 1] = 1.0
    pos[:, :, 2] = hip_z[:, None]
    pos[:, sk.HIPS, 1] = 0.95
    for j, x in ((sk.UPPER_LEG_L, 0.1), (sk.UPPER_LEG_R, -0.1), (sk.UPPER_ARM_L, 0.18),
                 (sk.UPPER_ARM_R, -0.18)):
        pos[:, j, 0] = x
    for foot, (a, b) in enumerate(((sk.FOOT_L, sk.TOES_L), (sk.FOOT_R, sk.TOES_R))):
        pos[:, a] = feet[:, foot]
        pos[:, b] = feet[:, foot] + (0, -0.045, 0.12)
    return pos.astype(np.float32), dt


def test_contacts_on_procedural_walk():
    pos, dt = procedural_walk()
    c = ct.detect_contacts(pos, dt)
    assert c.shape == (len(pos), 2) and c.dtype == bool
    assert c[:15].all() and c[-15:].all()              # standing at both ends
    assert len(ct.contact_intervals(c[:, 1])) == 4      # right: stand, 2 steps, final stand
    assert len(ct.contact_intervals(c[:, 0])) == 4
    assert not c[26, 1] and c[26, 0]                    # right foot in the air mid-swing
    assert ct.foot_sliding(pos, dt, c) < 0.02


def test_procedural_walk_segments_begin_steady_end():
    pos, dt = procedural_walk(steps=6)
    a = sg.analyse(pos, dt, "walk")
    names = [p.name for p in a.primitives]
    assert a.starts_standing and a.ends_standing and a.clean, a.problems
    assert names == ["walk_beginLeftStance", "walk_rightStance", "walk_leftStance",
                     "walk_rightStance", "walk_leftStance", "walk_endRightStance"]
    prims = a.primitives
    assert all(b.start == q.end for q, b in zip(prims[:-1], prims[1:]))
    steady = [p for p in prims if "_begin" not in p.name and "_end" not in p.name]
    assert all(p.duration == pytest.approx(16 * dt) for p in steady)
    assert prims[0].start < 20 + 2 and prims[-1].end < len(pos)
    assert sg.transitions(prims)[0] == ("walk_beginLeftStance", "walk_rightStance")


def test_procedural_run_with_flight_segments_begin_steady_end():
    # swings (14 frames) longer than steps (11 frames): both feet in the air between steps
    pos, dt = procedural_walk(steps=7, step_frames=11, swing_frames=14, stride=0.6, lift=0.2)
    c = ct.detect_contacts(pos, dt)
    assert (~c[30:90].any(axis=1)).sum() >= 6                # flight phases
    a = sg.analyse(pos, dt, "run")
    assert a.clean, a.problems
    names = [p.name for p in a.primitives]
    assert names[0] == "run_beginLeftStance" and names[-1].startswith("run_end")
    assert len(names) == 7 and _alternates(a.primitives)


def test_segment_mid_walk_clip_drops_partial_steps():
    pos, dt = procedural_walk(steps=8)
    cut = pos[45:120]          # starts and ends mid-walk
    a = sg.analyse(cut, dt, "walk")
    assert not a.starts_standing and not a.ends_standing and a.alternating
    names = [p.name for p in a.primitives]
    assert names and all("_begin" not in n and "_end" not in n for n in names)
    feet = [n.endswith("leftStance") for n in names]
    assert all(x != y for x, y in zip(feet[:-1], feet[1:]))


def test_primitive_names():
    assert sg.primitive_names("run") == [
        "run_beginLeftStance", "run_beginRightStance", "run_leftStance", "run_rightStance",
        "run_endLeftStance", "run_endRightStance"]


def test_extract_instances_and_dataset():
    pos, dt = procedural_walk(steps=6)
    prims = sg.segment(pos, dt)
    feat = fe.positions_to_features(pos, dt)
    inst = sg.extract_instances(feat, prims, 60)
    clips, durs = inst["walk_rightStance"]
    assert clips.shape == (2, 60, 66) and durs.shape == (2,)
    q = [p for p in prims if p.name == "walk_rightStance"][0]
    assert np.allclose(clips[0, 0, :63], feat[q.start, :63], atol=1e-6)
    assert np.allclose(clips[0, -1, :63], feat[q.end, :63], atol=1e-6)
    # the resampled step covers the same ground when played back over its duration
    orig = fe.features_to_positions(feat[q.start:q.end + 1], dt)[-1, 0]
    back = fe.features_to_positions(clips[0], durs[0] / 59)[-1, 0]
    assert np.abs(orig - back).max() < 1e-4 and abs(orig[2]) > 0.2
    inst2, seqs, trans = sg.segment_dataset([(pos, dt), (pos[45:120], dt)], "walk")
    assert inst2["walk_rightStance"][0].shape[0] >= 3
    assert seqs[0][0] == "walk_beginLeftStance" and seqs[0][-1] == "walk_endRightStance"
    assert trans[("walk_rightStance", "walk_leftStance")] >= 2


def _alternates(prims):
    feet = [p.name.lower().endswith("leftstance") for p in prims]
    return all(x != y for x, y in zip(feet[:-1], feet[1:]))


def test_real_walk_file_begins_standing_and_alternates(mocap_dir):
    # the one walk file of the capture that starts from standing
    pos, ft = dataset.load_canonical(mocap_dir / "dataset-2_walk_normal_001.bvh")
    a = sg.analyse(pos, ft, "walk")
    assert a.starts_standing and a.alternating and not a.problems
    names = [p.name for p in a.primitives]
    assert names[0] in ("walk_beginLeftStance", "walk_beginRightStance")
    assert len(names) >= 10 and _alternates(a.primitives)
    assert all(0.3 <= p.duration <= 0.9 for p in a.primitives)
    assert len(sg.sequences(a.primitives)) == 1


def test_real_walk_file_ends_standing(mocap_dir):
    pos, ft = dataset.load_canonical(mocap_dir / "dataset-2_walk-turn-left_normal_032.bvh")
    a = sg.analyse(pos, ft, "walk")
    assert a.ends_standing and a.alternating
    assert a.primitives[-1].name in ("walk_endLeftStance", "walk_endRightStance")
    assert _alternates(a.primitives)


@pytest.mark.parametrize("name", ["dataset-2_run_normal_001.bvh",
                                  "dataset-2_run_exhausted_002.bvh",
                                  "dataset-2_walk_elderly_001.bvh",
                                  "dataset-2_walk-turn-right_masculine_006.bvh"])
def test_real_files_alternate_feet(mocap_dir, name):
    pos, ft = dataset.load_canonical(mocap_dir / name)
    action = dataset.action_of(name)
    a = sg.analyse(pos, ft, action)
    assert a.alternating and not a.problems, a.problems
    assert len(a.primitives) >= 4 and _alternates(a.primitives)
    assert all(p.name.startswith(action + "_") for p in a.primitives)
    lo, hi = (0.25, 0.55) if action == "run" else (0.3, 1.1)
    assert all(lo <= p.duration <= hi for p in a.primitives)
    # stance feet barely slide in real capture
    assert ct.foot_sliding(pos, ft, a.contacts) < 0.15
