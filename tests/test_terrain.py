"""Uneven ground: height fields, and walks put on a terrain with their planted feet on it."""
import numpy as np
import pytest

from locostyle import skeleton as sk
from locostyle import synthesis, terrain
from test_synthesis import lib  # noqa: F401  (the tiny trained library fixture)

FEET = [sk.FOOT_L, sk.TOES_L, sk.FOOT_R, sk.TOES_R]


def test_height_field_is_bilinear_and_held_at_its_border():
    hf = terrain.HeightField([[0.0, 1.0], [2.0, 3.0]], cell=2.0, origin=(10.0, 20.0))
    assert hf(np.array([10.0]), np.array([20.0]))[0] == 0.0
    assert hf(np.array([11.0]), np.array([21.0]))[0] == pytest.approx(1.5)
    assert hf(np.array([12.0]), np.array([20.0]))[0] == pytest.approx(1.0)
    assert hf(np.array([50.0]), np.array([50.0]))[0] == pytest.approx(3.0)   # beyond: border
    with pytest.raises(ValueError, match="2D grid"):
        terrain.HeightField([1.0, 2.0], cell=1.0)
    with pytest.raises(ValueError, match="cell"):
        terrain.HeightField([[0, 0], [0, 0]], cell=0.0)
    with pytest.raises(ValueError, match="NaN"):
        terrain.HeightField([[0, np.nan], [0, 0]], cell=1.0)


def test_flat_ground_changes_nothing(lib):  # noqa: F811
    a = synthesis.generate_motion(lib, steps=8, seed=2)
    b = synthesis.generate_motion(lib, steps=8, seed=2, ground=lambda x, z: np.zeros_like(x))
    assert np.abs(a.positions - b.positions).max() < 6e-3


def test_planted_feet_stand_on_slope_and_bumps(lib):  # noqa: F811
    """On a 10-degree slope with 30 cm bumps every 3 m, each planted foot joint is as high
    above the terrain under it as it was above the flat floor (within 3 cm on the tiny
    synthetic library; 2 cm on real capture: test_quality_real), and the body rides up the
    slope with its feet."""
    ground = terrain.slope_and_bumps(slope_deg=10.0, bump=0.3)
    for seed in range(2):
        flat = synthesis.generate_motion(lib, steps=10, seed=seed)
        g = synthesis.generate_motion(lib, steps=10, seed=seed, ground=ground)
        q = g.positions[:, FEET].astype(np.float64)
        qf = flat.positions[:, FEET].astype(np.float64)
        rest = np.percentile(qf[..., 1], 5, axis=0)
        speed = np.linalg.norm(np.gradient(qf[..., [0, 2]], axis=0), axis=-1) / g.frame_time
        planted = (qf[..., 1] - rest < 0.03) & (speed < 0.5)
        above = q[..., 1] - ground(q[..., 0], q[..., 2])
        assert planted.mean() > 0.2
        assert np.abs(above - qf[..., 1])[planted].max() < 0.03
        # the whole walk climbs with the slope (about tan(10 deg) of the distance walked)
        climb = g.positions[-1, 0, 1] - g.positions[0, 0, 1]
        dz = g.positions[-1, 0, 2] - g.positions[0, 0, 2]
        assert climb == pytest.approx(np.tan(np.radians(10.0)) * dz, abs=0.15)
        # bone lengths stay the skeleton's (the legs re-solved by IK)
        bones = sk.bone_lengths(g.positions.astype(np.float64))
        np.testing.assert_allclose(bones, np.broadcast_to(lib.skeleton.bone_lengths(), bones.shape),
                                   atol=2e-3)


def test_a_bad_ground_function_is_a_clear_error(lib):  # noqa: F811
    with pytest.raises(ValueError, match="ground function"):
        synthesis.generate_motion(lib, steps=4, seed=0, ground=lambda x, z: np.zeros(3))


def test_a_foot_that_comes_to_rest_at_the_end_stands_on_the_ground_under_its_ankle():
    """The walk's last contact: flat, heel up, heel down again (the rest pose): its last
    frames are keyed to the terrain under the ankle, not under the toe where the heel was
    up (4.5 cm apart on a 10-degree slope with bumps)."""
    from locostyle import pose
    F = 40
    pos = np.zeros((F, 21, 3), np.float32)
    _, _, ankle, toe = pose.LEGS["L"]
    pos[:, ankle] = (0.0, 0.08, 1.0)
    pos[:, toe] = (0.0, 0.03, 1.15)
    pos[10:25, ankle, 1] = 0.08 + np.sin(np.linspace(0, np.pi, 15)) * 0.06   # heel up, then down
    planted = np.ones(F, bool)
    phases = terrain._foot_phases(pos, planted, ankle)
    assert len(phases) == 1
    start, end, lift, rest = phases[0]
    assert (start, end) == (0, F) and 10 < lift < rest < 25
    ground = lambda x, z: 0.3 * np.asarray(z)           # noqa: E731  (rises 4.5 cm over the foot)
    h = terrain.foot_offsets(pos, planted, ankle, toe, ground)
    assert h[-1] == pytest.approx(0.3 * 1.0)            # under the ankle
    assert h[rest - 1] == pytest.approx(0.3 * 1.15)     # on its toe: under the toe
    # a contact that does not reach the walk's end keeps its toe phase to its end
    planted[-3:] = False
    assert terrain._foot_phases(pos, planted, ankle)[0][3] == F - 3
