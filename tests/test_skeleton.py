"""Skeleton mapping onto the 21 canonical joints, units and fingerprints."""
import json

import numpy as np
import pytest

from locostyle import bvh, dataset
from locostyle import skeleton as sk

ROT = ("Zrotation", "Xrotation", "Yrotation")
ROOT_CH = ("Xposition", "Yposition", "Zposition") + ROT


def build_motion(joints, frames=3, scale=1.0):
    """bvh.Motion from [(name, parent name or None, offset)] with zero rotations."""
    names = [j[0] for j in joints]
    parents = [names.index(j[1]) if j[1] else -1 for j in joints]
    offsets = np.array([j[2] for j in joints], dtype=np.float32) * scale
    channels = [ROOT_CH if p < 0 else ROT for p in parents]
    n_ch = sum(len(c) for c in channels)
    values = np.zeros((frames, n_ch), dtype=np.float32)
    values[:, :3] = offsets[0]
    values[:, 2] = np.arange(frames) * 0.05 * scale   # walk forward a little
    return bvh.Motion.from_arrays(names, parents, offsets, channels, 1 / 30, values)


def cmu_joints():
    """A CMU-named skeleton (metres) with the extra joints CMU files have."""
    j = [("Hips", None, (0, 0.95, 0)),
         ("LHipJoint", "Hips", (0.05, -0.05, 0)), ("LeftUpLeg", "LHipJoint", (0.05, 0, 0)),
         ("LeftLeg", "LeftUpLeg", (0, -0.42, 0)), ("LeftFoot", "LeftLeg", (0, -0.41, 0)),
         ("LeftToeBase", "LeftFoot", (0, -0.05, 0.12)),
         ("RHipJoint", "Hips", (-0.05, -0.05, 0)), ("RightUpLeg", "RHipJoint", (-0.05, 0, 0)),
         ("RightLeg", "RightUpLeg", (0, -0.42, 0)), ("RightFoot", "RightLeg", (0, -0.41, 0)),
         ("RightToeBase", "RightFoot", (0, -0.05, 0.12)),
         ("LowerBack", "Hips", (0, 0.05, 0)), ("Spine", "LowerBack", (0, 0.1, 0)),
         ("Spine1", "Spine", (0, 0.15, 0)), ("Neck", "Spine1", (0, 0.12, 0)),
         ("Neck1", "Neck", (0, 0.05, 0)), ("Head", "Neck1", (0, 0.08, 0))]
    for side, s in (("Left", 1), ("Right", -1)):
        j += [(f"{side}Shoulder", "Spine1", (s * 0.04, 0.1, 0)),
              (f"{side}Arm", f"{side}Shoulder", (s * 0.15, 0, 0)),
              (f"{side}ForeArm", f"{side}Arm", (s * 0.28, 0, 0)),
              (f"{side}Hand", f"{side}ForeArm", (s * 0.25, 0, 0)),
              (f"{side}HandIndex1", f"{side}Hand", (s * 0.08, 0, 0))]
    return j


def mixamo_joints(prefix="mixamorig:"):
    j = [("Hips", None, (0, 95, 0)), ("Spine", "Hips", (0, 10, 0)), ("Spine1", "Spine", (0, 12, 0)),
         ("Spine2", "Spine1", (0, 13, 0)), ("Neck", "Spine2", (0, 15, 0)),
         ("Head", "Neck", (0, 10, 0)), ("HeadTop_End", "Head", (0, 18, 0))]
    for side, s in (("Left", 1), ("Right", -1)):
        j += [(f"{side}Shoulder", "Spine2", (s * 6, 10, 0)), (f"{side}Arm", f"{side}Shoulder", (s * 12, 0, 0)),
              (f"{side}ForeArm", f"{side}Arm", (s * 27, 0, 0)), (f"{side}Hand", f"{side}ForeArm", (s * 25, 0, 0)),
              (f"{side}UpLeg", "Hips", (s * 9, -5, 0)), (f"{side}Leg", f"{side}UpLeg", (0, -42, 0)),
              (f"{side}Foot", f"{side}Leg", (0, -41, 0)), (f"{side}ToeBase", f"{side}Foot", (0, -6, 12))]
    return [(prefix + n, prefix + p if p else None, o) for n, p, o in j]


def test_canonical_order_and_parents():
    assert sk.CANONICAL_JOINTS[:5] == ("Hips", "Spine", "Chest", "Neck", "Head")
    assert sk.CANONICAL_JOINTS[16] == "Toes_L" and sk.CANONICAL_JOINTS[20] == "Toes_R"
    p = sk.CANONICAL_PARENTS
    assert p[0] == -1 and p[5] == 2 and p[9] == 2 and p[13] == 0 and p[17] == 0
    assert all(p[i] < i for i in range(1, 21))


def test_mocap_skeleton_maps_skipping_joint_root(mocap_dir):
    motion = bvh.read(mocap_dir / "dataset-2_walk_normal_001.bvh")
    idx = sk.map_motion(motion)
    assert [motion.joint_names[i] for i in idx] == list(sk.CANONICAL_JOINTS)
    assert "joint_Root" not in [motion.joint_names[i] for i in idx]
    pos, ft = dataset.load_canonical(motion)
    assert pos.shape == (motion.n_frames, 21, 3) and pos.dtype == np.float32
    assert ft == pytest.approx(1 / 30, rel=1e-4)
    assert 0.85 < pos[0, 0, 1] < 1.0          # hips about 93 cm above the floor, in metres
    assert pos[:, sk.TOES_L, 1].min() < 0.06  # toes on the ground


def test_cmu_names_map_automatically_and_units_detected():
    motion = build_motion(cmu_joints())
    idx = sk.map_motion(motion)
    got = dict(zip(sk.CANONICAL_JOINTS, [motion.joint_names[i] for i in idx]))
    assert got["Spine"] == "Spine" and got["Chest"] == "Spine1" and got["Neck"] == "Neck"
    assert got["UpperLeg_L"] == "LeftUpLeg" and got["Toes_R"] == "RightToeBase"
    assert got["LowerArm_L"] == "LeftForeArm" and got["Shoulder_R"] == "RightShoulder"
    pos, _ = dataset.load_canonical(motion)   # metres: auto keeps them
    assert pos[0, 0, 1] == pytest.approx(0.95, abs=1e-6)
    cm = build_motion(cmu_joints(), scale=100.0)
    pos_cm, _ = dataset.load_canonical(cm)
    assert np.allclose(pos_cm, pos, atol=1e-5)
    pos_in, _ = dataset.load_canonical(motion, units="inch")
    assert pos_in[0, 0, 1] == pytest.approx(0.95 * 0.0254, rel=1e-5)
    # cgspeed's CMU BVH files use the CMU length unit (0.0254 / 0.45 m, legs ~15 units)
    cmu_units = build_motion(cmu_joints(), scale=1 / (0.0254 / 0.45))
    assert dataset.detect_scale(cmu_units) == pytest.approx(0.0254 / 0.45)
    assert np.allclose(dataset.load_canonical(cmu_units)[0], pos, atol=1e-5)
    inches = build_motion(cmu_joints(), scale=1 / 0.0254)
    assert dataset.detect_scale(inches) == pytest.approx(0.0254)
    with pytest.raises(ValueError, match="unknown units"):
        dataset.load_canonical(motion, units="furlong")


def test_mixamo_names_with_namespace_prefix():
    motion = build_motion(mixamo_joints())
    idx = sk.map_motion(motion)
    names = [motion.joint_names[i] for i in idx]
    assert names[0] == "mixamorig:Hips" and names[2] == "mixamorig:Spine2"
    assert names[sk.JOINT_INDEX["Hand_L"]] == "mixamorig:LeftHand"
    other = build_motion(mixamo_joints("mixamorig1:"))
    assert [other.joint_names[i].split(":")[1] for i in sk.map_motion(other)] == \
        [n.split(":")[1] for n in names]
    assert sk.map_motion(motion, "mixamo").tolist() == idx.tolist()


def test_json_map_file(tmp_path):
    names = {c: f"bone_{i:02d}" for i, c in enumerate(sk.CANONICAL_JOINTS)}
    joints = []
    for i, c in enumerate(sk.CANONICAL_JOINTS):
        p = sk.CANONICAL_PARENTS[i]
        joints.append((names[c], names[sk.CANONICAL_JOINTS[p]] if p >= 0 else None,
                       (0.1 * (i % 3), 0.1 if i else 1.0, 0.0)))
    motion = build_motion(joints)
    with pytest.raises(ValueError, match="missing"):
        sk.map_motion(motion)
    path = tmp_path / "map.json"
    path.write_text(json.dumps(names))
    idx = sk.map_motion(motion, str(path))
    assert idx.tolist() == list(range(21))
    assert sk.map_motion(motion, names).tolist() == list(range(21))
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"Pelvis": "bone_00"}))
    with pytest.raises(ValueError, match="unknown canonical joints.*Pelvis"):
        sk.map_motion(motion, bad)


def test_missing_joints_are_listed():
    joints = [j for j in cmu_joints() if j[0] not in ("LeftToeBase", "RightHand", "RightHandIndex1")]
    motion = build_motion(joints)
    with pytest.raises(ValueError) as exc:
        sk.map_motion(motion)
    msg = str(exc.value)
    assert "Toes_L" in msg and "Hand_R" in msg and "'cmu'" in msg
    assert "Hips" not in msg.split("missing")[1].split("]")[0]
    with pytest.raises(ValueError, match="Toes_L.*expected 'LeftToeBase'"):
        sk.map_motion(motion, "cmu")


def test_fingerprint_is_stable_and_sensitive():
    a = sk.motion_fingerprint(build_motion(cmu_joints()), scale=1.0)
    b = sk.motion_fingerprint(build_motion(cmu_joints(), frames=7), scale=1.0)
    assert a == b and len(a) == 16
    longer = [(n, p, (o[0], o[1] * 1.1, o[2]) if n == "LeftLeg" else o) for n, p, o in cmu_joints()]
    assert sk.motion_fingerprint(build_motion(longer), scale=1.0) != a
    tiny = [(n, p, (o[0] + 1e-5, o[1], o[2]) if n == "LeftLeg" else o) for n, p, o in cmu_joints()]
    assert sk.motion_fingerprint(build_motion(tiny), scale=1.0) == a
