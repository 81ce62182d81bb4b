"""The leg odometry's twist and covariances (quadruped_grasp.leg_odometry; its position:
test/test_torso_pose.py): the angular velocity is the gyro's, or the turn between two IMU
orientations without one; the covariances follow OdometryNoise's model."""

from __future__ import annotations

import numpy as np
import pytest

from quadruped_grasp import names
from quadruped_grasp.frames import quaternion_xyzw_from_matrix
from quadruped_grasp.leg_kinematics import (
    TorsoPose,
    default_leg_geometry,
    legs_for_torso_pose,
    rotation_rpy,
)
from quadruped_grasp.leg_odometry import CONTACT_TOLERANCE_M, LegOdometry, OdometryNoise
from quadruped_grasp.standing import standing_joint_positions


def turn(odom: LegOdometry, steps: int, yaw_rate: float, gyro=None):
    """The torso turning in place over planted feet at ``yaw_rate``, one state per 20 ms."""
    geom, stand = default_leg_geometry(), standing_joint_positions()
    for k in range(steps):
        pose = TorsoPose(yaw=yaw_rate * 0.02 * k)
        joints = {**stand, **legs_for_torso_pose(geom, stand, pose)}
        q = quaternion_xyzw_from_matrix(rotation_rpy(0.0, 0.0, pose.yaw))
        s = odom.update(1.0 + 0.02 * k, joints, q, imu_angular_velocity=gyro)
    return s


def test_the_yaw_rate_comes_from_the_imu_orientations_without_a_gyro():
    s = turn(LegOdometry(default_leg_geometry()), 5, yaw_rate=0.3)
    np.testing.assert_allclose(s.angular_velocity, [0.0, 0.0, 0.3], atol=1e-9)


def test_the_gyro_is_the_angular_velocity_when_the_imu_has_one():
    s = turn(LegOdometry(default_leg_geometry()), 5, yaw_rate=0.3, gyro=(0.01, -0.02, 0.29))
    np.testing.assert_allclose(s.angular_velocity, [0.01, -0.02, 0.29])
    nan = turn(LegOdometry(default_leg_geometry()), 5, 0.3, gyro=(float("nan"), 0.0, 0.0))
    np.testing.assert_allclose(nan.angular_velocity, [0.0, 0.0, 0.3], atol=1e-9)  # not a reading


def test_the_position_covariance_grows_with_the_path_and_the_twist_with_the_speed():
    noise = OdometryNoise()
    odom = LegOdometry(default_leg_geometry())
    geom, stand = default_leg_geometry(), standing_joint_positions()
    covariances = []
    for k in range(11):  # 5 cm ahead over 0.2 s: 0.25 m/s
        joints = {**stand, **legs_for_torso_pose(geom, stand, TorsoPose(x=0.005 * k))}
        s = odom.update(0.02 * k, joints, (0.0, 0.0, 0.0, 1.0))
        covariances.append(noise.pose_covariance(s))
    first, last = covariances[0], covariances[-1]
    assert first[0, 0] == pytest.approx(noise.position_floor**2)
    xy = noise.position_floor + noise.drift_per_metre * 0.05
    assert np.diag(last)[:3] == pytest.approx([xy**2, xy**2, noise.height**2])
    assert np.diag(last)[3:] == pytest.approx([noise.orientation**2] * 3)
    assert np.count_nonzero(last - np.diag(np.diag(last))) == 0  # diagonal
    twist = noise.twist_covariance(s)
    v = noise.velocity_floor + noise.drift_per_metre * 0.25
    assert np.diag(twist) == pytest.approx([v**2] * 3 + [noise.angular_velocity**2] * 3)
    assert all(np.all(np.linalg.eigvalsh(c) > 0) for c in (first, last, twist))


def descending_touch_downs(odom: LegOdometry, cycles: int = 3):
    """Crawl cycles with the base still: each leg in turn lifted 3 cm (swing, out of the stance
    set), then set down by the gait's plan (stance) while the leg is still lowering it, over 9
    states of 20 ms. Yields each state's estimate."""
    from quadruped_grasp.leg_kinematics import feet_in_base, legs_for_feet

    geom = odom.geom
    nominal = feet_in_base(geom, standing_joint_positions())
    legs = ("lh", "lf", "rh", "rf")
    t = 0.0
    for _ in range(cycles):
        for leg in legs:
            for k in range(10):
                feet = dict(nominal)
                feet[leg] = nominal[leg] + np.array([0.0, 0.0, 0.03 * (1 - k / 9)])
                t += 0.02
                stance = legs if k else [other for other in legs if other != leg]
                yield odom.update(t, legs_for_feet(geom, feet), (0.0, 0.0, 0.0, 1.0), stance)


def test_the_height_does_not_drift_when_a_foot_set_down_is_still_descending():
    """In a delayed loop the gait's plan sets a foot down (stance) while the leg is still
    lowering it. Integrated, each such descent reads as the base rising (the height drifted
    0.5 m in 80 s of walking with 50-250 ms of loop delay in MuJoCo: the module's docstring);
    the height over the feet down does not drift, nor does the position over planted feet."""
    geom = default_leg_geometry()
    odom = LegOdometry(geom, height_from_feet=True)
    for s in descending_touch_downs(odom):
        # at most a quarter of the contact tolerance while a foot is nearly down
        assert abs(s.position[2]) <= CONTACT_TOLERANCE_M / 4 + 1e-9
    np.testing.assert_allclose(s.position, 0.0, atol=1e-9)
    integrated = LegOdometry(geom)  # the default, integrated: 9 cm up after the same cycles
    *_, z = descending_touch_downs(integrated)
    assert z.position[2] == pytest.approx(12 * 0.03 / 4, abs=1e-6)  # each descent counted
    # a squat over the planted feet: the height follows the legs at once
    stand = standing_joint_positions()
    t = odom.state.stamp
    for k in range(1, 6):
        t += 0.02
        joints = {**stand, **legs_for_torso_pose(geom, stand, TorsoPose(z=-0.01 * k))}
        s = odom.update(t, joints, (0.0, 0.0, 0.0, 1.0), stance=("lh", "lf", "rh", "rf"))
    assert s.position[2] == pytest.approx(-0.05, abs=1e-9)


@pytest.mark.parametrize("height_from_feet", [False, True])
def test_the_estimate_does_not_depend_on_the_stance_sets_order(height_from_feet):
    """The leg controller passes the stance as a set, whose order of strings changes from
    process to process (hash randomisation): two lockstep runs of one seed differed in the
    odometry's last bits (with the height from the feet, at 0.24 s). The estimate is the same
    to the bit for the stance in any order."""
    import itertools

    from quadruped_grasp.leg_kinematics import feet_in_base, legs_for_feet

    geom = default_leg_geometry()
    rng = np.random.default_rng(1)
    nominal = feet_in_base(geom, standing_joint_positions())
    states = []
    for k in range(60):
        feet = {leg: nominal[leg] + rng.normal(0.0, 0.003, 3) for leg in names.LEGS}
        q = np.array([*rng.normal(0.0, 0.02, 3), 1.0])
        states.append((0.02 * (k + 1), legs_for_feet(geom, feet), tuple(q / np.linalg.norm(q))))
    runs = []
    for order in itertools.permutations(names.LEGS):
        odom = LegOdometry(geom, height_from_feet=height_from_feet)
        runs.append([odom.update(t, j, q, list(order)).position.copy() for t, j, q in states])
    for run in runs[1:]:
        for a, b in zip(run, runs[0], strict=True):
            assert np.array_equal(a, b)
