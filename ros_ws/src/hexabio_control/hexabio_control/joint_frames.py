"""The coordinates a joint load controller works in: the COR's, or a joint's JCS.

The joint load controller (joint_load.JointLoadController) is a per-DOF law on six
coordinates q and the six loads L dual to them, with dL/dq the specimen's stiffness. Two
coordinate systems give it those:

- ``CorCoordinates`` (protocols with ``coordinates: cor``, the default): q is the COR's
  offset from its home pose (position and X-Y-Z fixed angles, hexabio_control.protocol), L
  the load applied to the specimen at the COR in COR axes.
- ``JcsCoordinates`` (``coordinates: jcs``): q is the knee's Grood & Suntay joint coordinate
  system (hexabio_biomech.jcs: [medial shift, anterior drawer, distraction, flexion,
  varus, internal rotation], m and rad, anatomical signs), less its value at the rig's home
  pose; L the JCS loads of the load applied to the tibia (the projections on the JCS axes,
  with the same signs: a positive load drives its coordinate positively). The femur is on
  the fixed reaction mount and the tibia moves with the COR. Each control cycle converts the
  measured pose and wrench into them, and the command back into a platform setpoint: the
  tibia pose of the commanded coordinates (jcs.tibia_pose_from_jcs) and its twist
  (jcs.twist_from_jcs_rates).

The JCS needs the two bones' anatomical frames, from landmarks the lab digitises with the
specimen mounted and the rig at home (``joint frames`` files, ``read_joint_frames``):
coordinates in the home COR frame, the femur's FHC, FLE, FME and the tibia's TLC, TMC, LM,
MM (jcs.FEMUR_LANDMARKS, jcs.TIBIA_LANDMARKS). The tibia's frame is then fixed in the COR
frame, the femur's in the base.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import numpy.typing as npt
from pydantic import Field, ValidationError
import yaml

from hexabio_biomech import jcs
from hexabio_biomech.anatomy import AnatomyError
from hexabio_control.protocol.cor import CorSetpoint
from hexabio_control.protocol.spec import ProtocolError, validation_fields
from hexabio_core.schema import read_yaml, StrictModel

Vec3 = Annotated[list[Annotated[float, Field(allow_inf_nan=False)]],
                 Field(min_length=3, max_length=3)]


class JointFramesError(ValueError):
    """A joint frames file is malformed or its landmarks are degenerate; names the field."""


class JointFramesSpec(StrictModel):
    """A joint frames document: a knee's landmarks, digitised at home (read_joint_frames).

    Attributes
    ----------
    schema_version : 1
        The document's schema.
    joint : 'knee'
        The joint (default 'knee').
    side : 'right' or 'left'
        The knee's side.
    frame : 'cor_home'
        The landmarks' coordinates: the COR frame at home, m.
    femur : dict of str to [x, y, z]
        The femur's landmarks (jcs.FEMUR_LANDMARKS: FHC, FLE, FME), m.
    tibia : dict of str to [x, y, z]
        The tibia's landmarks (jcs.TIBIA_LANDMARKS: TLC, TMC, LM, MM), m.
    """

    schema_version: Literal[1]
    joint: Literal['knee'] = 'knee'
    side: Literal['right', 'left']
    frame: Literal['cor_home']  # the landmarks' coordinates: the COR frame at home, m
    femur: dict[str, Vec3]
    tibia: dict[str, Vec3]


class JointFrames:
    """A knee's anatomical frames on the rig.

    Parameters
    ----------
    spec : JointFramesSpec
        The validated document.
    source : str, optional
        Where it came from, for the messages (a file's path).

    Attributes
    ----------
    T_home_cor_femur : (4, 4) ndarray
        The femur in the home COR frame (fixed in the base), m.
    T_cor_tibia : (4, 4) ndarray
        The tibia in the COR frame (it moves with the COR), m.
    side : str
        'right' or 'left'.
    spec : JointFramesSpec
        As given.
    source : str
        As given.

    Raises
    ------
    JointFramesError
        The landmarks are degenerate.
    """

    def __init__(self, spec: JointFramesSpec, source: str = '<dict>'):
        self.spec, self.side, self.source = spec, spec.side, source
        try:
            self.T_home_cor_femur = jcs.femur_frame(spec.femur, spec.side)
            self.T_cor_tibia = jcs.tibia_frame(spec.tibia, spec.side)
        except AnatomyError as err:
            raise JointFramesError(f'joint frames {source}: {err}') from None


def joint_frames_from_dict(data: Any, source: str = '<dict>') -> JointFrames:
    """Validate a parsed joint frames document into JointFrames.

    Parameters
    ----------
    data : Any
        The parsed document (a mapping, as JointFramesSpec).
    source : str, optional
        Where it came from, for the messages (a file's path).

    Returns
    -------
    JointFrames
        The knee's frames.

    Raises
    ------
    JointFramesError
        The document is malformed (the message names the fields) or its landmarks are
        degenerate.
    """
    try:
        return JointFrames(JointFramesSpec.model_validate(data), source)
    except ValidationError as err:
        fields = '; '.join(f'{f}: {m}' for f, m in validation_fields(err))
        raise JointFramesError(f'invalid joint frames {source}: {fields}') from None


def read_joint_frames(path: str | Path) -> JointFrames:
    """Read and validate a joint frames file.

    Parameters
    ----------
    path : str or Path
        The YAML file.

    Returns
    -------
    JointFrames
        The knee's frames.

    Raises
    ------
    JointFramesError
        The file cannot be read or parsed, its document is malformed or its landmarks are
        degenerate.
    """
    data = read_yaml(path, JointFramesError, 'joint frames')
    return joint_frames_from_dict(data, str(path))


def write_joint_frames(path: str | Path, side: str, femur: dict, tibia: dict) -> Path:
    """Write a joint frames file of landmarks (name -> (3,) m, home COR frame).

    The document is validated first: what is written reads back.

    Parameters
    ----------
    path : str or Path
        The YAML file to write.
    side : str
        'right' or 'left'.
    femur, tibia : dict of str to (3,) array_like
        The bones' landmarks, m in the home COR frame.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    JointFramesError
        The document would not read back (malformed, or its landmarks degenerate).
    """
    doc = {'schema_version': 1, 'joint': 'knee', 'side': side, 'frame': 'cor_home',
           'femur': {k: [float(x) for x in v] for k, v in femur.items()},
           'tibia': {k: [float(x) for x in v] for k, v in tibia.items()}}
    joint_frames_from_dict(doc, str(path))  # what is written reads back
    path = Path(path)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def offset_from_cor_pose(T_home_cor: np.ndarray, T_base_cor: np.ndarray) -> np.ndarray:
    """Protocol offset of a COR pose: its position and X-Y-Z fixed angles from home.

    The inverse of protocol.cor.CorSetpoint.pose up to the platform frame.

    Parameters
    ----------
    T_home_cor : (4, 4) ndarray
        The COR's home pose in base, m.
    T_base_cor : (4, 4) ndarray
        The COR's pose in base, m.

    Returns
    -------
    (6,) ndarray
        Position in home COR axes, m, and X-Y-Z fixed angles (R = Rz Ry Rx), rad, of
        T_home_cor^-1 T_base_cor.
    """
    Rh = T_home_cor[:3, :3]
    R = Rh.T @ T_base_cor[:3, :3]
    p = Rh.T @ (T_base_cor[:3, 3] - T_home_cor[:3, 3])
    return np.array([p[0], p[1], p[2], math.atan2(R[2, 1], R[2, 2]),
                     -math.asin(max(-1.0, min(1.0, R[2, 0]))), math.atan2(R[1, 0], R[0, 0])])


class CorCoordinates:
    """q: the COR's protocol offset from home; L: the load on the specimen at the COR.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig (its T_home and T_platform_cor).

    Attributes
    ----------
    names : tuple of str
        The DOFs: x, y, z, rx, ry, rz.
    rig : hexabio_kinematics.Rig
        As given.
    T_home_cor : (4, 4) ndarray
        The COR's home pose in base, m.
    cor_setpoint : protocol.cor.CorSetpoint
        The rig's.
    """

    names = ('x', 'y', 'z', 'rx', 'ry', 'rz')

    def __init__(self, rig):
        self.rig = rig
        self.T_home_cor = rig.T_home @ rig.T_platform_cor
        self.cor_setpoint = CorSetpoint(rig)

    def measure(self, wrench_cor: npt.ArrayLike,
                T_base_cor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The load on the specimen and the COR offset, of the specimen's wrench and COR pose.

        Parameters
        ----------
        wrench_cor : (6,) array_like
            The specimen's wrench on the platform at the COR, COR axes, [force N; moment
            N*m].
        T_base_cor : (4, 4) ndarray
            The COR pose in base, m.

        Returns
        -------
        load : (6,) ndarray
            The load on the specimen at the COR, COR axes, N and N*m (-wrench_cor).
        offset : (6,) ndarray
            The COR's protocol offset, m and rad.
        """
        return -np.asarray(wrench_cor, dtype=float), offset_from_cor_pose(self.T_home_cor,
                                                                          T_base_cor)

    def setpoint(self, q: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Platform pose and twist (protocol.cor.CorSetpoint's) for q and dq/dt.

        Parameters
        ----------
        q : (6,) ndarray
            COR offset, m and rad.
        u : (6,) ndarray
            Its rate dq/dt, m/s and rad/s.

        Returns
        -------
        T_base_platform : (4, 4) ndarray
            Platform pose in base, m.
        twist : (6,) ndarray
            Platform twist [v; w] in base axes (v of the platform origin), m/s and rad/s.
        """
        return self.cor_setpoint(q, u)


class JcsCoordinates:
    """q: the knee's JCS coordinates less their home values; L: the JCS loads on the tibia.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig (its T_home and T_platform_cor).
    frames : JointFrames
        The knee's anatomical frames.

    Attributes
    ----------
    names : tuple of str
        The DOFs, jcs.JCS_COORDINATES.
    rig, frames : hexabio_kinematics.Rig, JointFrames
        As given.
    side : str
        The knee's side, 'right' or 'left'.
    T_home_cor : (4, 4) ndarray
        The COR's home pose in base, m.
    T_base_femur : (4, 4) ndarray
        The femur in base, m.
    T_cor_tibia, T_tibia_cor : (4, 4) ndarray
        The tibia in the COR frame and its inverse, m.
    T_cor_platform : (4, 4) ndarray
        The platform in the COR frame, m.
    q_home : (6,) ndarray
        The JCS coordinates at the rig's home pose, m and rad.
    """

    names = jcs.JCS_COORDINATES

    def __init__(self, rig, frames: JointFrames):
        self.rig, self.frames, self.side = rig, frames, frames.side
        self.T_home_cor = rig.T_home @ rig.T_platform_cor
        self.T_base_femur = self.T_home_cor @ frames.T_home_cor_femur
        self.T_cor_tibia = frames.T_cor_tibia
        self.T_tibia_cor = np.linalg.inv(frames.T_cor_tibia)
        self.T_cor_platform = np.linalg.inv(rig.T_platform_cor)
        self.q_home = jcs.jcs_coordinates(self.T_base_femur, self.T_home_cor @ self.T_cor_tibia,
                                          self.side)
        # the COR's wrench to the tibia origin: w_t = X w_cor (a fixed transform)
        R, p = self.T_tibia_cor[:3, :3], self.T_tibia_cor[:3, 3]
        X = np.zeros((6, 6))
        X[:3, :3] = R
        X[3:, :3] = _skew(p) @ R
        X[3:, 3:] = R
        self._X_tibia_cor = X

    def tibia_pose(self, T_base_cor: np.ndarray) -> np.ndarray:
        """The tibia's pose in base at a COR pose.

        Parameters
        ----------
        T_base_cor : (4, 4) ndarray
            The COR pose in base, m.

        Returns
        -------
        T_base_tibia : (4, 4) ndarray
            The tibia pose in base, m.
        """
        return np.asarray(T_base_cor, dtype=float) @ self.T_cor_tibia

    def measure(self, wrench_cor: npt.ArrayLike,
                T_base_cor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The JCS loads on the tibia and the JCS offsets, of the specimen's wrench and COR pose.

        Parameters
        ----------
        wrench_cor : (6,) array_like
            The specimen's wrench on the platform at the COR, COR axes, [force N; moment
            N*m].
        T_base_cor : (4, 4) ndarray
            The COR pose in base, m.

        Returns
        -------
        load : (6,) ndarray
            The JCS loads on the tibia, N and N*m.
        offset : (6,) ndarray
            The JCS coordinates less home, m and rad.
        """
        T_t = self.tibia_pose(T_base_cor)
        w_tibia = self._X_tibia_cor @ -np.asarray(wrench_cor, dtype=float)
        load = jcs.jcs_loads(self.T_base_femur, T_t, w_tibia, self.side)
        return load, jcs.jcs_coordinates(self.T_base_femur, T_t, self.side) - self.q_home

    def cor_load_map(self) -> np.ndarray:
        """The map A of JCS loads L at home to the load on the specimen at the COR: A @ L.

        A load protocol's targets go through it to the rig's load limits before it runs.

        Returns
        -------
        A : (6, 6) ndarray
            The load on the specimen at the COR (COR axes, N and N*m) of JCS loads L at home
            (N and N*m) is A @ L.
        """
        T_t = self.T_home_cor @ self.T_cor_tibia
        A = np.empty((6, 6))
        X_cor_tibia = np.linalg.inv(self._X_tibia_cor)
        for j in range(6):
            e = np.zeros(6)
            e[j] = 1.0
            A[:, j] = X_cor_tibia @ jcs.wrench_from_jcs_loads(self.T_base_femur, T_t, e,
                                                             self.side)
        return A

    def absolute(self, q: npt.ArrayLike) -> np.ndarray:
        """JCS coordinates of offsets q (from home).

        Parameters
        ----------
        q : (6,) array_like
            JCS offsets from home, m and rad.

        Returns
        -------
        (6,) ndarray
            The JCS coordinates, m and rad: q + q_home.
        """
        return np.asarray(q, dtype=float) + self.q_home

    def cor_pose(self, q: npt.ArrayLike) -> np.ndarray:
        """The COR pose in base at JCS offsets q.

        Parameters
        ----------
        q : (6,) array_like
            JCS offsets from home, m and rad.

        Returns
        -------
        T_base_cor : (4, 4) ndarray
            The COR pose in base, m.
        """
        T_t = jcs.tibia_pose_from_jcs(self.T_base_femur, self.absolute(q), self.side)
        return T_t @ self.T_tibia_cor

    def setpoint(self, q: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Platform pose and twist in base for JCS offsets q and rates u.

        Parameters
        ----------
        q : (6,) ndarray
            JCS offsets from home, m and rad.
        u : (6,) ndarray
            Their rates, m/s and rad/s.

        Returns
        -------
        T_base_platform : (4, 4) ndarray
            Platform pose in base, m.
        twist : (6,) ndarray
            Platform twist [v of the platform origin; w], base axes, m/s and rad/s, as
            protocol.cor.CorSetpoint gives them.
        """
        T_t = jcs.tibia_pose_from_jcs(self.T_base_femur, self.absolute(q), self.side)
        V_t = jcs.twist_from_jcs_rates(self.T_base_femur, T_t, u, self.side)  # tibia body
        T_p = T_t @ self.T_tibia_cor @ self.T_cor_platform
        R_t = T_t[:3, :3]
        w = R_t @ V_t[3:]
        v_t = R_t @ V_t[:3]  # the tibia origin's velocity, base axes
        v = v_t + np.cross(w, T_p[:3, 3] - T_t[:3, 3])
        return T_p, np.r_[v, w]


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def coordinates_for(rig, lp, frames: JointFrames | None):
    """The coordinates a load protocol's DOFs are in (CorCoordinates or JcsCoordinates).

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig.
    lp : joint_load.LoadProtocol
        The load protocol (its ``coordinates``: 'cor', the default, or 'jcs').
    frames : JointFrames or None
        The joint's anatomical frames, which a JCS protocol needs.

    Returns
    -------
    CorCoordinates or JcsCoordinates
        The protocol's coordinates on the rig.

    Raises
    ------
    ProtocolError
        A JCS protocol has no joint frames.
    """
    if getattr(lp, 'coordinates', 'cor') == 'jcs':
        if frames is None:
            raise ProtocolError(lp.source, [('coordinates', (
                'jcs needs the joint frames: a joint frames file of the digitised landmarks '
                '(joint_load_controller\'s joint_frames_file; hexabio study tibial-tray '
                'writes and uses one; hexabio load-trial reports COR protocols only)'))])
        return JcsCoordinates(rig, frames)
    return CorCoordinates(rig)
