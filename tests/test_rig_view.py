"""The rig in 3-D (issue #15): rig_view's core draws the legs between the joints the rig's
inverse kinematics gives, colours them by force and by limit margin and refuses bad input by
name; the rig_view node in a real graph puts base -> platform (the measured pose, its stamp)
on /tf, the static frames on /tf_static and the rig's markers on hexabio/rig/markers."""

import math
import time

from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from scipy.spatial.transform import Rotation
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from hexabio_bringup.graph import default_specs, Graph
from hexabio_core.streams import TOPICS
from hexabio_kinematics import default_rig
from hexabio_kinematics.kinematics import inverse_kinematics, workspace_check
from hexabio_kinematics.rig_view import (
    ARROW,
    BACKLASH_RGBA,
    LIMIT_RGBA,
    LINE_STRIP,
    RigState,
    RigView,
    SAFE_RGBA,
    ViewParams,
    ZERO_RGBA,
)
from hexabio_kinematics.transforms import pose_from_xyzrpy

GRAPH_TIMEOUT = 60.0  # s, discovery and the first messages on a loaded 2-core host


@pytest.fixture(scope='module')
def rig():
    return default_rig()


@pytest.fixture(scope='module')
def view(rig):
    return RigView(rig)


def state(rig, T, force=1000.0, redundant_force=-2000.0, wrench=(10.0, -20.0, 300.0,
                                                                  1.0, 2.0, -3.0)):
    return RigState(T_base_platform=T, actuator_length=inverse_kinematics(rig, T),
                    actuator_force=np.broadcast_to(np.asarray(force, dtype=float), (6,)),
                    sensing_length=inverse_kinematics(rig, T, 'sensing'),
                    redundant_length=0.43, redundant_force=redundant_force,
                    wrench_load_cell=np.array(wrench))


def by_ns(markers):
    out = {}
    for m in markers:
        out.setdefault(m.ns, {})[m.id] = m
    return out


def tilted(rig):
    return rig.T_home @ pose_from_xyzrpy([0.01, -0.02, 0.015, 0.05, -0.03, 0.1])


# ---- the core ---------------------------------------------------------------------------
def test_legs_end_at_the_joints_of_the_inverse_kinematics(rig, view):
    T = tilted(rig)
    markers = by_ns(view.markers(state(rig, T)))
    for legs, ns in (('actuator', 'actuator_legs'), ('sensing', 'sensing_legs')):
        base, plat = rig.leg_points(legs)
        lengths = inverse_kinematics(rig, T, legs)
        assert sorted(markers[ns]) == list(range(6))
        for i, m in markers[ns].items():
            assert m.type == LINE_STRIP and m.frame == 'base'
            np.testing.assert_allclose(m.points[0], base[i], atol=1e-12)
            np.testing.assert_allclose(m.points[1], (T @ np.append(plat[i], 1.0))[:3],
                                       atol=1e-12)
            assert np.linalg.norm(m.points[1] - m.points[0]) == pytest.approx(lengths[i],
                                                                              abs=1e-12)
    leg = rig.redundant_leg
    (redundant,) = markers['redundant_leg'].values()
    np.testing.assert_allclose(redundant.points, [leg.base_point,
                                                  (T @ np.append(leg.platform_point, 1))[:3]],
                               atol=1e-12)
    joints = markers['actuator_joints'][0].points
    np.testing.assert_allclose(joints[:6], rig.base_points, atol=1e-12)
    np.testing.assert_allclose(joints[6:], (T[:3, :3] @ rig.platform_points.T).T + T[:3, 3],
                               atol=1e-12)


def test_transforms_are_the_pose_and_the_rig_frames(rig, view):
    T = tilted(rig)
    (dynamic,) = view.dynamic_transforms(T)
    assert (dynamic.parent, dynamic.child) == ('base', 'platform')
    np.testing.assert_array_equal(dynamic.T, T)
    static = {(t.parent, t.child): t.T for t in view.static_transforms()}
    assert set(static) == {('platform', 'load_cell'), ('platform', 'specimen_cor')}
    np.testing.assert_array_equal(static['platform', 'load_cell'], rig.T_platform_load_cell)
    np.testing.assert_array_equal(static['platform', 'specimen_cor'], rig.T_platform_cor)
    prefixed = RigView(rig, frame_prefix='rig2/')
    assert {(t.parent, t.child) for t in prefixed.static_transforms()} == {
        ('rig2/platform', 'rig2/load_cell'), ('rig2/platform', 'rig2/specimen_cor')}
    assert {m.frame for m in prefixed.markers(state(rig, T))} == {
        'rig2/base', 'rig2/platform', 'rig2/load_cell', 'rig2/specimen_cor'}


def test_plates_specimen_and_wrench_arrows(rig, view):
    wrench = np.array([100.0, -200.0, 3000.0, 10.0, 20.0, -30.0])
    markers = by_ns(view.markers(state(rig, rig.T_home, wrench=wrench)))
    assert markers['base_plate'][0].frame == 'base'
    assert markers['platform_plate'][0].frame == 'platform'
    # a disc through the joint circle: wider than the outermost joint
    radius = np.linalg.norm(rig.platform_points[:, :2], axis=1).max()
    assert markers['platform_plate'][0].scale[0] > 2 * radius
    assert markers['specimen'][0].frame == 'specimen_cor'
    p = ViewParams()
    for ns, vector in (('load_cell_force', p.force_scale * wrench[:3]),
                       ('load_cell_moment', p.moment_scale * wrench[3:])):
        arrow = markers[ns][0]
        assert arrow.type == ARROW and arrow.frame == 'load_cell'
        np.testing.assert_allclose(arrow.points, [np.zeros(3), vector], atol=1e-15)


def leg_colors(view, rig, force):
    markers = by_ns(view.markers(state(rig, rig.T_home, force=force)))
    return np.array([markers['actuator_legs'][i].rgba for i in range(6)])


def test_leg_colour_follows_force_and_flags_the_backlash_band_and_the_limit(rig, view):
    p = ViewParams()
    forces = np.array([0.0, 0.5 * p.backlash_force, 2000.0, 6000.0, -4000.0, p.max_leg_force])
    rgba = leg_colors(view, rig, forces)
    np.testing.assert_array_equal(rgba[0], BACKLASH_RGBA)
    np.testing.assert_array_equal(rgba[1], BACKLASH_RGBA)
    assert rgba[2][0] > rgba[2][2] and rgba[3][0] > rgba[3][2]  # push: red over blue
    # more force, further from the zero colour
    assert np.linalg.norm(rgba[3] - ZERO_RGBA) > np.linalg.norm(rgba[2] - ZERO_RGBA) > 0
    assert rgba[4][2] > rgba[4][0]  # pull: blue over red
    np.testing.assert_array_equal(rgba[5], LIMIT_RGBA)
    # the redundant leg against its own limits: tension inside them is no limit
    lo, hi = rig.redundant_leg.force_limits
    for f, at_limit in ((0.5 * (lo + hi), False), (0.5 * hi, True), (1.1 * lo, True)):
        markers = by_ns(view.markers(state(rig, rig.T_home, redundant_force=f)))
        assert (markers['redundant_leg'][0].rgba == LIMIT_RGBA).all() == at_limit, f


def z_pose_with_stroke_margin(rig, margin):
    """The home pose lowered until the actuator legs are ``margin`` m above min stroke
    (bisection on the inverse kinematics)."""
    lo, hi = 0.0, 0.2
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        T = rig.T_home.copy()
        T[2, 3] -= mid
        if inverse_kinematics(rig, T).min() - rig.actuator_stroke[0] > margin:
            lo = mid
        else:
            hi = mid
    T = rig.T_home.copy()
    T[2, 3] -= lo
    return T


def test_joint_colour_follows_the_margin_to_stroke_and_joint_limits(rig, view):
    home = by_ns(view.markers(state(rig, rig.T_home)))
    np.testing.assert_array_equal(home['actuator_joints'][0].colors,
                                  np.tile(SAFE_RGBA, (12, 1)))
    p = ViewParams()
    T = z_pose_with_stroke_margin(rig, 0.2 * p.stroke_warning)
    report = workspace_check(rig, T)
    assert report.stroke_margin.min() == pytest.approx(0.2 * p.stroke_warning, abs=1e-9)
    near = by_ns(view.markers(state(rig, T)))['actuator_joints'][0].colors
    assert (near[:, 0] > near[:, 1]).all()  # red over green: within 20 % of the warning
    assert not (near == LIMIT_RGBA).all(axis=1).any()
    beyond = z_pose_with_stroke_margin(rig, -0.002)
    assert not workspace_check(rig, beyond).ok
    colors = by_ns(view.markers(state(rig, beyond)))['actuator_joints'][0].colors
    np.testing.assert_array_equal(colors, np.tile(LIMIT_RGBA, (12, 1)))
    # a joint angle near its limit colours that joint, not the other end
    tilt = math.radians(10.0)
    T_tilt = rig.T_home @ pose_from_xyzrpy([0.0, 0.0, 0.0, tilt, 0.0, 0.0])
    angles = workspace_check(rig, T_tilt)
    margins = view.relative_margins(T_tilt)['actuator']
    np.testing.assert_allclose(margins[:, 1], np.minimum(
        (rig.actuator_max_joint_angle[1] - angles.platform_joint_angle) / p.joint_warning,
        angles.stroke_margin / p.stroke_warning), rtol=1e-9)


@pytest.mark.parametrize('field, value, match', [
    ('T_base_platform', np.full((4, 4), np.nan), 'T_base_platform must be finite'),
    ('T_base_platform', np.eye(3), r'T_base_platform must have shape \(4, 4\)'),
    ('T_base_platform', np.diag([2.0, 1.0, 1.0, 1.0]), 'T_base_platform is not a rigid'),
    ('actuator_force', np.array([1.0, np.nan, 0, 0, 0, 0]), 'actuator_force must be finite'),
    ('sensing_length', np.zeros(5), r'sensing_length must have shape \(6,\)'),
    ('redundant_force', math.nan, 'redundant_force must be finite'),
    ('wrench_load_cell', np.full(6, np.inf), 'wrench_load_cell must be finite'),
])
def test_bad_input_is_refused_naming_the_field(rig, view, field, value, match):
    good = state(rig, rig.T_home)
    bad = RigState(**{**good.__dict__, field: value})
    with pytest.raises(ValueError, match=match):
        view.markers(bad)
    if field == 'T_base_platform':
        with pytest.raises(ValueError, match=match):
            view.dynamic_transforms(value)


def test_view_parameters_are_checked_by_name():
    with pytest.raises(ValueError, match=r'force_scale: must be in \[1e-09, 1\] m/N'):
        ViewParams(force_scale=-1.0)  # a field of the node's table: its range
    with pytest.raises(ValueError, match='leg_width must be a positive finite number'):
        ViewParams(leg_width=0.0)
    with pytest.raises(ValueError, match='backlash_force .* must be below max_leg_force'):
        ViewParams(backlash_force=1e4, max_leg_force=9e3)


# ---- the node in a real graph -------------------------------------------------------------
def quaternion_matrix(q):
    return Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()


def stamp_key(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_rig_view_node_publishes_the_frames_and_markers_of_the_running_rig(install_dir,
                                                                           tmp_path, rig):
    specs = default_specs(clock='realtime', view=True)
    assert [s.executable for s in specs] == ['sim_rig', 'sensing_frame_estimator',
                                            'leg_servo', 'rig_view']
    poses, tf, tf_static, markers = {}, [], [], []
    rclpy.init()
    node = rclpy.create_node('test_rig_view')
    try:
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(PoseStamped, TOPICS['platform_pose'],
                                 lambda m: poses.__setitem__(stamp_key(m.header.stamp), m),
                                 reliable)
        node.create_subscription(TFMessage, '/tf', tf.append, reliable)
        node.create_subscription(TFMessage, '/tf_static', tf_static.append, QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        node.create_subscription(MarkerArray, '/hexabio/rig/markers', markers.append,
                                 reliable)
        with Graph(specs, tmp_path / 'logs', 'processes') as graph:
            graph.wait_ready(timeout=GRAPH_TIMEOUT)
            deadline = time.monotonic() + GRAPH_TIMEOUT

            def seen(messages, stamp_of) -> int:  # of these, how many point at a pose seen
                return sum(stamp_key(stamp_of(m)) in poses for m in messages)

            # until enough /tf and markers carry stamps of poses the test's own reader got
            # (it loses some on a loaded host: then it takes longer, it does not fail)
            while time.monotonic() < deadline and not (
                    len(tf) >= 20 and tf_static and len(markers) >= 5
                    and seen(tf, lambda m: m.transforms[0].header.stamp) >= 5
                    and seen(markers, lambda m: m.markers[0].header.stamp) >= 1):
                for _ in range(20):
                    rclpy.spin_once(node, timeout_sec=0.05)
            assert all(graph.alive().values())
            # the poses a late /tf or marker message points at are in by now
            end = time.monotonic() + 0.5
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    assert len(tf) >= 20 and tf_static and len(markers) >= 5, (len(tf), len(tf_static),
                                                                len(markers))

    static = {(t.header.frame_id, t.child_frame_id): t.transform
              for t in tf_static[-1].transforms}
    assert set(static) == {('platform', 'load_cell'), ('platform', 'specimen_cor')}
    for key, T_rig in ((('platform', 'load_cell'), rig.T_platform_load_cell),
                       (('platform', 'specimen_cor'), rig.T_platform_cor)):
        t = static[key]
        np.testing.assert_allclose([t.translation.x, t.translation.y, t.translation.z],
                                   T_rig[:3, 3], atol=1e-12)
        np.testing.assert_allclose(quaternion_matrix(t.rotation), T_rig[:3, :3], atol=1e-12)

    matched = 0
    for message in tf:
        (t,) = message.transforms
        assert (t.header.frame_id, t.child_frame_id) == ('base', 'platform')
        pose = poses.get(stamp_key(t.header.stamp))
        if pose is None:
            continue  # the test's reliable reader may have lost it to a full host
        matched += 1
        p = pose.pose
        np.testing.assert_allclose([t.transform.translation.x, t.transform.translation.y,
                                    t.transform.translation.z],
                                   [p.position.x, p.position.y, p.position.z], atol=1e-9)
        np.testing.assert_allclose(quaternion_matrix(t.transform.rotation),
                                   quaternion_matrix(p.orientation), atol=1e-9)
    # every /tf carries a pose's stamp; how many of those poses the test's own reader still
    # holds depends on the host (a 1 kHz Python reader falls behind on a loaded 2-core host)
    assert matched >= 5, f'{matched} of {len(tf)} /tf stamps are stamps of poses seen'

    checked = 0
    for message in markers:
        by = {}
        for m in message.markers:
            by.setdefault(m.ns, {})[m.id] = m
        for ns, count in (('actuator_legs', 6), ('sensing_legs', 6), ('base_plate', 1),
                          ('platform_plate', 1), ('specimen', 1), ('load_cell_force', 1),
                          ('load_cell_moment', 1)):
            assert sorted(by.get(ns, {})) == list(range(count)), ns
        assert by['load_cell_force'][0].header.frame_id == 'load_cell'
        pose = poses.get(stamp_key(message.markers[0].header.stamp))
        if pose is None:
            continue
        checked += 1
        o = pose.pose
        R, t = quaternion_matrix(o.orientation), np.array([o.position.x, o.position.y,
                                                            o.position.z])
        for legs, ns in (('actuator', 'actuator_legs'), ('sensing', 'sensing_legs')):
            base, plat = rig.leg_points(legs)
            for i in range(6):
                ends = [[q.x, q.y, q.z] for q in by[ns][i].points]
                np.testing.assert_allclose(ends, [base[i], R @ plat[i] + t], atol=1e-9)
    assert checked >= 1
