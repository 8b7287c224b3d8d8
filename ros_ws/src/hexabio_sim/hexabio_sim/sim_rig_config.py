"""What a simulated rig is built from: the sim_rig node's parameters as one table.

``SIM_RIG_PARAMS`` is the sim_rig node's table (hexabio_core.params: description, unit,
range, read_only) and ``SimRigConfig`` the object it builds, which checks its fields
against the same table. ``SimRigConfig.sim_params`` applies the overrides (watchdog, dead
mass, interlock limits) to the simulation parameter file; ``rig`` and ``specimen`` load the
files. The fault injection's table is hexabio_sim.faults' ``FAULT_INJECTION_PARAMS``.

Pure: no rclpy (hexabio_sim.nodes.sim_rig_node declares the tables).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from hexabio_core.arrays import Vec6
from hexabio_core.params import check_fields, Param, RIG_FILE, Table
from hexabio_kinematics import default_rig, load_rig
from hexabio_sim.params import (
    load_sim_params,
    SimParams,
    with_dead_mass,
    with_specimen_load_limits,
    with_watchdog,
)
from hexabio_sim.specimens import load_specimen
from hexabio_sim.specimens.base import Specimen

if TYPE_CHECKING:
    from hexabio_kinematics.rig import Rig

CLOCKS = ('lockstep', 'realtime')
_STEPS = 2 ** 62  # a step count's upper bound (an IntegerRange needs one)

SIM_RIG_PARAMS: Table = (
    RIG_FILE,
    Param('sim_params_file', '', 'simulation parameter YAML; empty = the shipped default'),
    Param('specimen_file', '', 'specimen YAML; empty = the default linear specimen'),
    Param('rate', 1000.0, 'publish and control rate', 'Hz', (1.0, 10000.0)),
    Param('clock', 'lockstep', "'lockstep': simulation time, one step per answered state "
          "(/clock; nodes use_sim_time); 'realtime': the wall clock", choices=CLOCKS),
    Param('lockstep_timeout', 10.0, 'lockstep: wall time without the answer to a state '
          'before a FAULT (a node lost)', 's', (0.1, 3600.0)),
    Param('lockstep_window', 200, 'lockstep: steps the estimator (platform/pose) may lag the '
          'rig by; the rig waits beyond it, so its writer history (1000) never overflows and '
          'nothing is lost', range=(1, 999)),
    Param('recorder_window', 500, 'lockstep: steps the recorder (its progress topic) may lag '
          'the rig by', range=(1, 999)),
    Param('run_until', -1, 'lockstep: steps granted from the start (the last step to run; '
          '-1: none until sim/run_until grants them)', range=(-1, _STEPS)),
    Param('publish_wrench_truth', False, 'also publish sim/specimen_wrench_true (1 kHz; '
          'joint load trials report against it)'),
    Param('watchdog_timeout', 0.0, "stale-command watchdog; 0 = the sim parameter file's",
          's', (0.0, 10.0)),
    Param('dead_mass', 0.0, 'mass added at the platform origin (dead-mass preload)', 'kg',
          (0.0, 10000.0)),
    Param('specimen_load_limits', [0.0] * 6, "interlock: |fx| |fy| |fz| N, |mx| |my| |mz| "
          "N*m at the COR beyond which the legs brake; all 0 = the sim parameter file's",
          range=(0.0, 1e9), length=6),
    Param('external_wrench', [0.0] * 6, 'constant wrench on the specimen at the COR, '
          '[fx fy fz] N, [mx my mz] N*m', range=(-1e9, 1e9), length=6),
)


@dataclass(frozen=True)
class SimRigConfig:
    """The sim_rig node's parameters (SI; SIM_RIG_PARAMS describes each).

    Attributes
    ----------
    rig_file, sim_params_file, specimen_file : str
        The rig, simulation parameter and specimen YAML files ('': the defaults).
    rate : float
        Publish and control rate, Hz.
    clock : str
        'lockstep' (simulation time) or 'realtime' (the wall clock).
    lockstep_timeout : float
        Wall time a state may wait for its answer before a FAULT, s.
    lockstep_window, recorder_window : int
        Steps the estimator and the recorder may lag the rig by.
    run_until : int
        Steps granted from the start (-1: none).
    publish_wrench_truth : bool
        Also publish the specimen's true wrench.
    watchdog_timeout : float
        Stale-command watchdog, s (0: the parameter file's).
    dead_mass : float
        Mass at the platform origin, kg (0: none).
    specimen_load_limits : list of float
        Interlock limits at the COR, [fx fy fz] N, [mx my mz] N*m (all 0: the file's).
    external_wrench : list of float
        Constant wrench on the specimen at the COR, specimen_cor axes, [f; m] N, N*m.

    Raises
    ------
    ValueError
        Naming the field, when a value is not one of its parameter's.
    """

    rig_file: str = ''
    sim_params_file: str = ''
    specimen_file: str = ''
    rate: float = 1000.0
    clock: str = 'lockstep'
    lockstep_timeout: float = 10.0
    lockstep_window: int = 200
    recorder_window: int = 500
    run_until: int = -1
    publish_wrench_truth: bool = False
    watchdog_timeout: float = 0.0
    dead_mass: float = 0.0
    specimen_load_limits: list[float] = field(default_factory=lambda: [0.0] * 6)
    external_wrench: list[float] = field(default_factory=lambda: [0.0] * 6)

    def __post_init__(self):
        check_fields(self, SIM_RIG_PARAMS)

    @property
    def lockstep(self) -> bool:
        """True on simulation time."""
        return self.clock == 'lockstep'

    def sim_params(self) -> SimParams:
        """The simulation parameters: the file's, with this config's overrides.

        Returns
        -------
        SimParams
            The file's (or the shipped default's), with watchdog_timeout, dead_mass and
            specimen_load_limits applied where they are set.

        Raises
        ------
        ValueError
            Naming the file or the field, when the file is not valid or an override is
            refused (e.g. a limit of 0 beside others > 0).
        """
        params = load_sim_params(self.sim_params_file or None)
        if self.watchdog_timeout:
            params = with_watchdog(params, self.watchdog_timeout)
        if self.dead_mass:
            params = with_dead_mass(params, self.dead_mass)
        if any(self.specimen_load_limits):
            params = with_specimen_load_limits(params, self.specimen_load_limits)
        return params

    def external(self) -> Vec6 | None:
        """The constant external wrench (6,) [f; m] N, N*m, or None when it is zero."""
        return np.array(self.external_wrench, dtype=float) if any(self.external_wrench) \
            else None

    def rig(self) -> Rig:
        """The rig of rig_file (the default rig when empty)."""
        return load_rig(self.rig_file) if self.rig_file else default_rig()

    def specimen(self, rig: Rig) -> Specimen:
        """The specimen of specimen_file on ``rig`` (the default specimen when empty)."""
        return load_specimen(rig, self.specimen_file or None)
