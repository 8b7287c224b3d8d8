"""The rig in 3-D: its frame tree and marker primitives from the rig and its measured state.

ROS-free (the rig_view node turns these into tf2_msgs/TFMessage and a MarkerArray, as
robot_state_publisher does for a URDF). Frames (REP 103, docs/architecture.md): ``base`` ->
``platform`` is the measured pose (dynamic); ``platform`` -> ``load_cell``
(rig.T_platform_load_cell) and ``platform`` -> ``specimen_cor`` (rig.T_platform_cor) are
static. Every frame name carries ``frame_prefix`` (a rig in a namespace).

What is drawn (``Primitive.ns``, one marker per id):
- ``base_plate``, ``platform_plate``: discs through the actuator joint circles;
- ``actuator_legs`` 0-5, ``redundant_leg`` 0: joint to joint (base frame), coloured by leg
  force over +-max_leg_force (push red, pull blue; BACKLASH_RGBA inside +-backlash_force,
  where a ballscrew leg crosses its backlash; LIMIT_RGBA at or beyond the limit; the
  redundant leg over its own force_limits);
- ``actuator_joints``, ``redundant_joints``: the joints (base points, then platform
  points), each coloured by its margin to the nearer of the leg's stroke and that joint's
  angle limit (workspace.limit_margins): green beyond the warning margins, red at the
  limit, LIMIT_RGBA beyond it;
- ``sensing_legs`` 0-5: the sensing frame's legs, coloured by the same margin;
- ``actuator_labels`` 0-5: each leg's measured length and force;
- ``specimen``: a sphere at the COR; ``load_cell_force``, ``load_cell_moment``: the
  load-cell wrench as two arrows from the load cell's origin (load_cell axes), scaled
  force_scale m/N and moment_scale m/(N*m).
"""
from __future__ import annotations

from dataclasses import dataclass, fields
import math

import numpy as np
import numpy.typing as npt

from hexabio_core.arrays import Mat4, Vec6
from hexabio_core.params import check_fields, Param, RIG_FILE, Table
from hexabio_kinematics.rig import Rig
from hexabio_kinematics.workspace import cor_offsets, limit_margins

Points = npt.NDArray[np.float64]  # (N, 3)
Colors = npt.NDArray[np.float64]  # (N, 4), rgba 0-1

# visualization_msgs/Marker types, mirrored under the message's own names
ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST = 0, 1, 2, 3, 4, 5
SPHERE_LIST, TEXT_VIEW_FACING = 7, 9

PUSH_RGBA = np.array([0.85, 0.10, 0.10, 1.0])
PULL_RGBA = np.array([0.10, 0.35, 0.90, 1.0])
ZERO_RGBA = np.array([0.80, 0.80, 0.80, 1.0])
BACKLASH_RGBA = np.array([1.00, 0.85, 0.00, 1.0])
LIMIT_RGBA = np.array([1.00, 0.00, 1.00, 1.0])
SAFE_RGBA = np.array([0.20, 0.75, 0.30, 1.0])
NEAR_RGBA = np.array([0.90, 0.10, 0.10, 1.0])
PLATE_RGBA = (0.55, 0.57, 0.60, 0.6)
SPECIMEN_RGBA = (0.95, 0.90, 0.75, 0.9)
FORCE_RGBA = (0.95, 0.45, 0.0, 1.0)
MOMENT_RGBA = (0.55, 0.0, 0.85, 1.0)
LABEL_RGBA = (1.0, 1.0, 1.0, 1.0)

PLATE_THICKNESS = 0.02  # m
PLATE_RIM = 0.03        # m beyond the outermost joint
ORTHONORMAL_TOL = 1e-6  # |R^T R - I| of a pose's rotation; the wire's quaternions are ~1e-15


@dataclass(frozen=True)
class ViewParams:
    """How the rig is drawn (SI).

    Attributes
    ----------
    max_leg_force : float
        Actuator legs are coloured by force over +-max_leg_force, N: the ballscrew legs'
        limit (servo max_force).
    backlash_force : float
        |f| below it is flagged (the preload margin), N; 0: none. Below max_leg_force.
    stroke_warning : float
        A stroke margin below it turns a joint red, m.
    joint_warning : float
        The same for a joint angle, rad.
    force_scale : float
        Load-cell force arrow length, m/N: 1 kN is a 50 mm arrow.
    moment_scale : float
        Load-cell moment arrow length, m/(N*m): 100 N*m is a 50 mm arrow.
    leg_width : float
        Actuator and redundant legs' width, m.
    sensing_leg_width : float
        Sensing legs' width, m.
    joint_size : float
        Joint sphere diameter, m.
    specimen_size : float
        Specimen sphere diameter, m.

    Raises
    ------
    ValueError
        When a value is not a positive finite number (backlash_force may be 0), or
        backlash_force is not below max_leg_force.
    """

    max_leg_force: float = 9000.0       # N: the ballscrew legs' limit (servo max_force)
    backlash_force: float = 600.0       # N: |f| below it flagged (the preload margin; 0: none)
    stroke_warning: float = 0.010       # m: a stroke margin below it turns a joint red
    joint_warning: float = math.radians(5.0)  # rad: the same for a joint angle
    force_scale: float = 5e-5           # m/N: 1 kN is a 50 mm arrow
    moment_scale: float = 5e-4          # m/(N*m): 100 N*m is a 50 mm arrow
    leg_width: float = 0.016            # m, actuator and redundant legs
    sensing_leg_width: float = 0.006    # m
    joint_size: float = 0.03            # m, joint sphere diameter
    specimen_size: float = 0.05         # m, specimen sphere diameter

    def __post_init__(self):
        check_fields(self, VIEW_PARAMS)  # the fields a node sets: its ranges and words
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)
                    and (v > 0.0 or f.name == 'backlash_force' and v == 0.0)):
                raise ValueError(f'{f.name} must be a positive finite number, got {v!r}')
        if self.backlash_force >= self.max_leg_force:
            raise ValueError(f'backlash_force ({self.backlash_force} N) must be below '
                             f'max_leg_force ({self.max_leg_force} N)')


# the rig_view node's own parameters (ViewParams': VIEW_PARAMS)
RIG_VIEW_PARAMS: Table = (
    RIG_FILE,
    Param('tf_rate', 50.0, '/tf publish rate', 'Hz', (0.1, 1000.0)),
    Param('marker_rate', 20.0, 'marker publish rate', 'Hz', (0.1, 100.0)),
    Param('frame_prefix', '', 'prefix of every frame name (a rig in a namespace), as '
          "robot_state_publisher's"),
)

# the fields the rig_view node declares as parameters (the sizes keep their defaults)
VIEW_PARAMS: Table = (
    Param('max_leg_force', ViewParams.max_leg_force,
          'actuator leg force at the end of the colour map (the limit)', 'N', (1.0, 1e6)),
    Param('backlash_force', ViewParams.backlash_force,
          'leg forces within +- this are flagged (backlash band)', 'N', (0.0, 1e6)),
    Param('stroke_warning', ViewParams.stroke_warning,
          'stroke margin below which a joint turns towards red', 'm', (1e-6, 1.0)),
    Param('joint_warning', ViewParams.joint_warning,
          'joint-angle margin below which a joint turns towards red', 'rad', (1e-6, math.pi)),
    Param('force_scale', ViewParams.force_scale, 'load-cell force arrow length per newton',
          'm/N', (1e-9, 1.0)),
    Param('moment_scale', ViewParams.moment_scale, 'load-cell moment arrow length per N*m',
          'm/(N*m)', (1e-9, 10.0)),
)


@dataclass(frozen=True)
class Transform:
    """The pose ``T`` (4, 4) of frame ``child`` in frame ``parent``.

    Attributes
    ----------
    parent, child : str
        Frame names (with the view's frame_prefix).
    T : Mat4
        T_parent_child.
    """

    parent: str
    child: str
    T: Mat4


@dataclass(frozen=True)
class Primitive:
    """One marker: what visualization_msgs/Marker carries, in SI.

    Attributes
    ----------
    ns : str
        Namespace (what is drawn, see the module docstring).
    id : int
        Marker id within ``ns``.
    type : int
        Marker type: ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST, SPHERE_LIST or
        TEXT_VIEW_FACING.
    frame : str
        Frame name.
    pose : Mat4
        Pose in ``frame``.
    scale : (3,) ndarray
        m; a line's width is scale[0]; an arrow with points: shaft diameter, head
        diameter, head length.
    rgba : (4,) ndarray
        Colour, 0-1.
    points : (N, 3) ndarray
        Points, m, in ``frame``.
    colors : (N, 4) ndarray or None
        Per-point colours, 0-1.
    text : str
        Text for TEXT_VIEW_FACING.
    """

    ns: str
    id: int
    type: int
    frame: str
    pose: Mat4
    scale: np.ndarray
    rgba: np.ndarray
    points: Points
    colors: Colors | None = None
    text: str = ''


@dataclass(frozen=True)
class RigState:
    """The measured state drawn: as hexabio_core.hardware.HardwareState and platform/pose.

    Attributes
    ----------
    T_base_platform : Mat4
        Pose of platform in base.
    actuator_length : Vec6
        Actuator leg lengths, m.
    actuator_force : Vec6
        Actuator leg forces, N (+ = push).
    sensing_length : Vec6
        Sensing leg lengths, m.
    redundant_length, redundant_force : float
        The redundant leg's length, m, and force, N (NaN on a rig without the leg).
    wrench_load_cell : Vec6
        [f; m], N and N*m at the load cell's origin, load_cell axes.
    """

    T_base_platform: Mat4
    actuator_length: Vec6
    actuator_force: Vec6
    sensing_length: Vec6
    redundant_length: float
    redundant_force: float
    wrench_load_cell: Vec6


def check_pose(T_base_platform: npt.ArrayLike, name: str = 'T_base_platform') -> Mat4:
    """Return T as a float (4, 4) rigid transform.

    Parameters
    ----------
    T_base_platform : (4, 4) array_like
        The pose.
    name : str
        Its name in the error.

    Returns
    -------
    Mat4
        The pose, float.

    Raises
    ------
    ValueError
        Naming ``name``, when it is not (4, 4), not finite, or not a rigid transform
        (|R^T R - I| above ORTHONORMAL_TOL, det R < 0 or a last row other than 0, 0, 0, 1).
    """
    T = np.asarray(T_base_platform, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f'{name} must have shape (4, 4), got {T.shape}')
    if not np.isfinite(T).all():
        raise ValueError(f'{name} must be finite, got {T.tolist()!r}')
    R = T[:3, :3]
    error = float(np.abs(R.T @ R - np.eye(3)).max())
    if error > ORTHONORMAL_TOL or np.linalg.det(R) < 0.0 or (T[3] != (0, 0, 0, 1)).any():
        raise ValueError(f'{name} is not a rigid transform (|R^T R - I| = {error:.3g}, '
                         f'limit {ORTHONORMAL_TOL}; last row {T[3].tolist()})')
    return T


def _vector(value: npt.ArrayLike, name: str, n: int) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (n,):
        raise ValueError(f'{name} must have shape ({n},), got {v.shape}')
    if not np.isfinite(v).all():
        raise ValueError(f'{name} must be finite, got {v.tolist()!r}')
    return v


def force_colors(force: np.ndarray, limits: tuple[float, float], backlash: float) -> Colors:
    """Colours (rgba, N x 4) of leg forces (N,), N.

    From ZERO_RGBA towards PUSH_RGBA (f > 0) or PULL_RGBA (f < 0), full at the larger
    |limit|; BACKLASH_RGBA where |f| < backlash; LIMIT_RGBA at or outside limits (lo, hi).

    Parameters
    ----------
    force : (N,) ndarray
        Leg forces, N (+ = push).
    limits : (float, float)
        (lo, hi), N.
    backlash : float
        N; 0: no backlash band.

    Returns
    -------
    Colors
        (N, 4) rgba, 0-1.
    """
    f = np.asarray(force, dtype=float)
    lo, hi = limits
    x = np.clip(np.abs(f) / max(abs(lo), abs(hi)), 0.0, 1.0)
    end = np.where((f >= 0.0)[:, None], PUSH_RGBA, PULL_RGBA)
    rgba = ZERO_RGBA + x[:, None] * (end - ZERO_RGBA)
    rgba[np.abs(f) < backlash] = BACKLASH_RGBA
    rgba[(f >= hi) | (f <= lo)] = LIMIT_RGBA
    return rgba


def margin_colors(relative: np.ndarray) -> Colors:
    """Colours (rgba, N x 4) of relative margins (N,) (margin / its warning margin).

    SAFE_RGBA at 1 and beyond, NEAR_RGBA at 0, LIMIT_RGBA below 0 (the limit is violated).

    Parameters
    ----------
    relative : (N,) ndarray
        Relative margins.

    Returns
    -------
    Colors
        (N, 4) rgba, 0-1.
    """
    r = np.asarray(relative, dtype=float)
    rgba = SAFE_RGBA + (1.0 - np.clip(r, 0.0, 1.0))[:, None] * (NEAR_RGBA - SAFE_RGBA)
    rgba[r < 0.0] = LIMIT_RGBA
    return rgba


class RigView:
    """Frames and markers of one rig; made once per rig, then called at the view's rates.

    Parameters
    ----------
    rig : Rig
        The rig drawn.
    params : ViewParams, optional
        How; default ViewParams().
    frame_prefix : str
        Prefix of every frame name (a rig in a namespace).

    Attributes
    ----------
    rig : Rig
        The rig drawn.
    params : ViewParams
        How it is drawn.
    frames : dict of str to str
        The frame names, prefixed, of 'base', 'platform', 'load_cell' and 'specimen_cor'.
    """

    def __init__(self, rig: Rig, params: ViewParams | None = None, frame_prefix: str = ''):
        self.rig = rig
        self.params = params or ViewParams()
        p = frame_prefix
        self.frames = {k: p + k for k in ('base', 'platform', 'load_cell', 'specimen_cor')}
        self._plates = [self._plate('base_plate', self.frames['base'], rig.base_points),
                        self._plate('platform_plate', self.frames['platform'],
                                    rig.platform_points)]
        self._specimen = Primitive('specimen', 0, SPHERE, self.frames['specimen_cor'],
                                   np.eye(4), np.full(3, self.params.specimen_size),
                                   np.array(SPECIMEN_RGBA), np.zeros((0, 3)))

    def static_transforms(self) -> list[Transform]:
        """The static frames: platform -> load_cell and platform -> specimen_cor (/tf_static)."""
        f = self.frames
        return [Transform(f['platform'], f['load_cell'], np.array(self.rig.T_platform_load_cell)),
                Transform(f['platform'], f['specimen_cor'], np.array(self.rig.T_platform_cor))]

    def dynamic_transforms(self, T_base_platform: npt.ArrayLike) -> list[Transform]:
        """The dynamic frame: base -> platform at the measured pose (/tf).

        Parameters
        ----------
        T_base_platform : (4, 4) array_like
            Pose of platform in base.

        Returns
        -------
        list of Transform
            The one transform.

        Raises
        ------
        ValueError
            Naming a bad pose (as check_pose).
        """
        T = check_pose(T_base_platform)
        return [Transform(self.frames['base'], self.frames['platform'], T.copy())]

    def check_state(self, state: RigState) -> RigState:
        """The state with float arrays.

        Parameters
        ----------
        state : RigState
            The measured state.

        Returns
        -------
        RigState
            The same values, arrays as float.

        Raises
        ------
        ValueError
            Naming the first bad field: a bad pose (as check_pose), an array not (6,) or
            not finite, or a non-finite redundant value on a rig with a redundant leg.
        """
        has_redundant = self.rig.redundant_leg is not None
        redundant = {}
        for name in ('redundant_length', 'redundant_force'):
            v = float(getattr(state, name))
            if has_redundant and not math.isfinite(v):
                raise ValueError(f'{name} must be finite on rig {self.rig.name!r} (it has a '
                                 f'redundant leg), got {v!r}')
            redundant[name] = v
        return RigState(
            T_base_platform=check_pose(state.T_base_platform),
            actuator_length=_vector(state.actuator_length, 'actuator_length', 6),
            actuator_force=_vector(state.actuator_force, 'actuator_force', 6),
            sensing_length=_vector(state.sensing_length, 'sensing_length', 6),
            wrench_load_cell=_vector(state.wrench_load_cell, 'wrench_load_cell', 6),
            **redundant)

    def relative_margins(self, T_base_platform: npt.ArrayLike) -> dict[str, np.ndarray]:
        """Per leg set the relative margins of its base and platform joints at a pose.

        A joint's relative margin is the nearer of the leg's stroke margin over
        stroke_warning and that joint's angle margin over joint_warning
        (workspace.limit_margins at this pose; < 0: violated).

        Parameters
        ----------
        T_base_platform : (4, 4) array_like
            Pose of platform in base.

        Returns
        -------
        dict of str to (legs, 2) ndarray
            Per leg set ('actuator', 'sensing', and 'redundant' on a rig with one), rows
            per leg, columns base and platform joint.

        Raises
        ------
        ValueError
            Naming a bad pose (as check_pose).
        """
        T = check_pose(T_base_platform)
        margins = limit_margins(self.rig, cor_offsets(self.rig, T))
        m = {k: float(v[0]) for k, v in margins.items()}
        s, j = self.params.stroke_warning, self.params.joint_warning
        prefixes = {'actuator': [f'actuator leg {i} ' for i in range(6)],
                    'sensing': [f'sensing leg {i} ' for i in range(6)]}
        if self.rig.redundant_leg is not None:
            prefixes['redundant'] = ['redundant leg ']
        out = {}
        for legs, names in prefixes.items():
            stroke = np.array([m[n + 'stroke'] for n in names]) / s
            joints = np.array([[m[n + 'base joint'], m[n + 'platform joint']]
                               for n in names]) / j
            out[legs] = np.minimum(joints, stroke[:, None])
        return out

    def markers(self, state: RigState) -> list[Primitive]:
        """Every marker of the rig at the measured state.

        Parameters
        ----------
        state : RigState
            The measured state.

        Returns
        -------
        list of Primitive
            The markers (see the module docstring).

        Raises
        ------
        ValueError
            Naming a bad field (as check_state).
        """
        state = self.check_state(state)
        rig, prm, base = self.rig, self.params, self.frames['base']
        T = state.T_base_platform
        R, t = T[:3, :3], T[:3, 3]
        margins = self.relative_margins(T)
        out = list(self._plates)

        A = np.asarray(rig.base_points)
        P = np.asarray(rig.platform_points) @ R.T + t
        limit = (-prm.max_leg_force, prm.max_leg_force)
        out += self._legs('actuator_legs', A, P, force_colors(
            state.actuator_force, limit, prm.backlash_force), prm.leg_width)
        out.append(self._joints('actuator_joints', A, P, margins['actuator']))
        mid = 0.5 * (A + P)
        for i in range(6):
            out.append(Primitive(
                'actuator_labels', i, TEXT_VIEW_FACING, base, _at(mid[i]),
                np.array([0.0, 0.0, 0.025]), np.array(LABEL_RGBA), np.zeros((0, 3)),
                text=f'{i}: {state.actuator_length[i] * 1e3:.1f} mm '
                     f'{state.actuator_force[i] / 1e3:+.2f} kN'))

        B = np.asarray(rig.sensing_base_points)
        E = np.asarray(rig.sensing_platform_points) @ R.T + t
        out += self._legs('sensing_legs', B, E, margin_colors(margins['sensing'].min(axis=1)),
                          prm.sensing_leg_width)

        leg = rig.redundant_leg
        if leg is not None:
            A7 = np.asarray(leg.base_point)[None]
            P7 = (R @ leg.platform_point + t)[None]
            # tension only: its force limits keep it off its backlash (LIMIT_RGBA), so no
            # band of its own
            out += self._legs('redundant_leg', A7, P7, force_colors(
                np.array([state.redundant_force]), leg.force_limits, 0.0), prm.leg_width)
            out.append(self._joints('redundant_joints', A7, P7, margins['redundant']))

        out.append(self._specimen)
        w = state.wrench_load_cell
        shaft = 0.4 * prm.leg_width
        for ns, vector, rgba in (('load_cell_force', prm.force_scale * w[:3], FORCE_RGBA),
                                 ('load_cell_moment', prm.moment_scale * w[3:], MOMENT_RGBA)):
            out.append(Primitive(ns, 0, ARROW, self.frames['load_cell'], np.eye(4),
                                 np.array([shaft, 2.0 * shaft, 3.0 * shaft]), np.array(rgba),
                                 np.stack([np.zeros(3), vector])))
        return out

    def _legs(self, ns: str, base_points: Points, platform_points: Points, rgba: Colors,
              width: float) -> list[Primitive]:
        base, scale = self.frames['base'], np.array([width, 0.0, 0.0])
        return [Primitive(ns, i, LINE_STRIP, base, np.eye(4), scale, rgba[i],
                          np.stack([base_points[i], platform_points[i]]))
                for i in range(len(base_points))]

    def _joints(self, ns: str, base_points: Points, platform_points: Points,
                relative: np.ndarray) -> Primitive:
        """The joints as one sphere list: base joints, then platform joints."""
        colors = margin_colors(np.concatenate([relative[:, 0], relative[:, 1]]))
        return Primitive(ns, 0, SPHERE_LIST, self.frames['base'], np.eye(4),
                         np.full(3, self.params.joint_size), np.array(SAFE_RGBA),
                         np.concatenate([base_points, platform_points]), colors)

    def _plate(self, ns: str, frame: str, joints: np.ndarray) -> Primitive:
        """A disc through a joint circle: centred under its joints, in their frame."""
        centre = np.asarray(joints).mean(axis=0)
        radius = float(np.linalg.norm(joints[:, :2] - centre[:2], axis=1).max()) + PLATE_RIM
        centre[2] -= 0.5 * PLATE_THICKNESS
        return Primitive(ns, 0, CYLINDER, frame, _at(centre),
                         np.array([2.0 * radius, 2.0 * radius, PLATE_THICKNESS]),
                         np.array(PLATE_RGBA), np.zeros((0, 3)))


def _at(p: np.ndarray) -> Mat4:
    T = np.eye(4)
    T[:3, 3] = p
    return T
