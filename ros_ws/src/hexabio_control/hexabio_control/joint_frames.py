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
from pydantic import BaseModel, ConfigDict, Field, ValidationError
import yaml

from hexabio_biomech import jcs
from hexabio_biomech.anatomy import AnatomyError
from hexabio_control.protocol.cor import CorSetpoint
from hexabio_control.protocol.spec import ProtocolError, validation_fields

Vec3 = Annotated[list[Annotated[float, Field(allow_inf_nan=False)]],
                 Field(min_length=3, max_length=3)]


class JointFramesError(ValueError):
    """A joint frames file is malformed or its landmarks are degenerate; names the field."""


class JointFramesSpec(BaseModel):
    model_config = ConfigDict(extra='forbid', frozen=True)

    schema_version: Literal[1]
    joint: Literal['knee'] = 'knee'
    side: Literal['right', 'left']
    frame: Literal['cor_home']  # the landmarks' coordinates: the COR frame at home, m
    femur: dict[str, Vec3]
    tibia: dict[str, Vec3]


class JointFrames:
    """A knee's anatomical frames on the rig: T_home_cor_femur (4, 4), the femur in the home
    COR frame (fixed in the base); T_cor_tibia (4, 4), the tibia in the COR frame (it moves
    with the COR); side."""

    def __init__(self, spec: JointFramesSpec, source: str = '<dict>'):
        self.spec, self.side, self.source = spec, spec.side, source
        try:
            self.T_home_cor_femur = jcs.femur_frame(spec.femur, spec.side)
            self.T_cor_tibia = jcs.tibia_frame(spec.tibia, spec.side)
        except AnatomyError as err:
            raise JointFramesError(f'joint frames {source}: {err}') from None


def joint_frames_from_dict(data: Any, source: str = '<dict>') -> JointFrames:
    try:
        return JointFrames(JointFramesSpec.model_validate(data), source)
    except ValidationError as err:
        fields = '; '.join(f'{f}: {m}' for f, m in validation_fields(err))
        raise JointFramesError(f'invalid joint frames {source}: {fields}') from None


def read_joint_frames(path: str | Path) -> JointFrames:
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise JointFramesError(f'cannot read joint frames {path}: {err}') from None
    return joint_frames_from_dict(data, str(path))


def write_joint_frames(path: str | Path, side: str, femur: dict, tibia: dict) -> Path:
    """A joint frames file of landmarks (name -> (3,) m, home COR frame)."""
    doc = {'schema_version': 1, 'joint': 'knee', 'side': side, 'frame': 'cor_home',
           'femur': {k: [float(x) for x in v] for k, v in femur.items()},
           'tibia': {k: [float(x) for x in v] for k, v in tibia.items()}}
    joint_frames_from_dict(doc, str(path))  # what is written reads back
    path = Path(path)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def offset_from_cor_pose(T_home_cor: np.ndarray, T_base_cor: np.ndarray) -> np.ndarray:
    """Protocol offset (6,) of a COR pose: position in home COR axes and X-Y-Z fixed angles
    (R = Rz Ry Rx) of T_home_cor^-1 T_base_cor; the inverse of protocol.cor.CorSetpoint.pose
    up to the platform frame."""
    Rh = T_home_cor[:3, :3]
    R = Rh.T @ T_base_cor[:3, :3]
    p = Rh.T @ (T_base_cor[:3, 3] - T_home_cor[:3, 3])
    return np.array([p[0], p[1], p[2], math.atan2(R[2, 1], R[2, 2]),
                     -math.asin(max(-1.0, min(1.0, R[2, 0]))), math.atan2(R[1, 0], R[0, 0])])


class CorCoordinates:
    """q: the COR's protocol offset from home; L: the load on the specimen at the COR."""

    names = ('x', 'y', 'z', 'rx', 'ry', 'rz')

    def __init__(self, rig):
        self.rig = rig
        self.T_home_cor = rig.T_home @ rig.T_platform_cor
        self.cor_setpoint = CorSetpoint(rig)

    def measure(self, wrench_cor: npt.ArrayLike,
                T_base_cor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(load (6,) on the specimen, offset (6,)) of the specimen's wrench on the platform
        at the COR (COR axes) and the COR pose."""
        return -np.asarray(wrench_cor, dtype=float), offset_from_cor_pose(self.T_home_cor,
                                                                          T_base_cor)

    def setpoint(self, q: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Platform pose (4, 4) and twist (6,) (protocol.cor.CorSetpoint's) for q, dq/dt."""
        return self.cor_setpoint(q, u)


class JcsCoordinates:
    """q: the knee's JCS coordinates less their home values; L: the JCS loads on the tibia."""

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
        return np.asarray(T_base_cor, dtype=float) @ self.T_cor_tibia

    def measure(self, wrench_cor: npt.ArrayLike,
                T_base_cor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(JCS loads (6,) on the tibia, JCS coordinates less home (6,)) of the specimen's
        wrench on the platform at the COR (COR axes) and the COR pose."""
        T_t = self.tibia_pose(T_base_cor)
        w_tibia = self._X_tibia_cor @ -np.asarray(wrench_cor, dtype=float)
        load = jcs.jcs_loads(self.T_base_femur, T_t, w_tibia, self.side)
        return load, jcs.jcs_coordinates(self.T_base_femur, T_t, self.side) - self.q_home

    def cor_load_map(self) -> np.ndarray:
        """A (6, 6): the load on the specimen at the COR (COR axes) of JCS loads L at home,
        A @ L (a load protocol's targets through the rig's load limits before it runs)."""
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
        """JCS coordinates of offsets q (from home)."""
        return np.asarray(q, dtype=float) + self.q_home

    def cor_pose(self, q: npt.ArrayLike) -> np.ndarray:
        """The COR pose (4, 4) in base at JCS offsets q (6,)."""
        T_t = jcs.tibia_pose_from_jcs(self.T_base_femur, self.absolute(q), self.side)
        return T_t @ self.T_tibia_cor

    def setpoint(self, q: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Platform pose (4, 4) and twist (6,) in base ([v of the platform origin; w], base
        axes, as protocol.cor.CorSetpoint gives them) for JCS offsets q and rates u."""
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
    """The coordinates a load protocol's DOFs are in (CorCoordinates or JcsCoordinates);
    ProtocolError when a JCS protocol has no joint frames."""
    if getattr(lp, 'coordinates', 'cor') == 'jcs':
        if frames is None:
            raise ProtocolError(lp.source, [('coordinates', (
                'jcs needs the joint frames: a joint frames file of the digitised landmarks '
                '(joint_load_controller\'s joint_frames_file; hexabio study tibial-tray '
                'writes and uses one; hexabio load-trial reports COR protocols only)'))])
        return JcsCoordinates(rig, frames)
    return CorCoordinates(rig)
