"""Joint load control for unconstrained testing (Ding 2013 ch. 4): the pure core.

Per degree of freedom [x, y, z, rx, ry, rz] at the specimen COR, a mode:

- POSITION: the DOF follows a motion waveform (m, rad: the protocol offset coordinates of
  hexabio_control.protocol);
- LOAD: it follows a load waveform (N, N*m);
- UNCONSTRAINED: it holds zero load (z: minus the follower load, a compression along the
  specimen's own z axis, which therefore follows the specimen).

Loads are those *applied to the specimen* at the COR in COR axes: the negative of the
wrench the specimen applies to the platform (the estimator's specimen/wrench), so that a
positive load moves the DOF positively and dL/dq is the specimen's stiffness.

Velocity-based load control (thesis Figs 4.2-4.5). The load error e = L_target - L (L
low-passed against the load-cell noise) drives the rate of the commanded offset,

    u = sat(g * s * sinh(e / s), +-v_max) + c_hat * dL_target/dt

(g the adaptive gain, s the sinh scale: linear for |e| << s, ever steeper beyond it; the
second term the feed-forward, c_hat an on-line estimate of the DOF's compliance dq/dL),
and the commanded offset integrates u. The gain adapts on line to the tracking (Fig 4.4):
every ``adapt_window`` s, a DOF whose error crossed its noise band ``oscillation_crossings``
times or more in the last ``oscillation_window`` s is oscillating and its bandwidth drops by
``adapt_down``; one whose error did not cross at all but stayed on one side by more than
``tolerance`` on average (it lags) gains ``adapt_up``; the gain is the bandwidth times the
DOF's on-line compliance estimate, within [gain_min, gain_max].
The stiffness of a spine changes ~10x between the neutral and the elastic zone, so a fixed
gain either follows slowly in the NZ or oscillates in the EZ: the adaptation trades one
against the other per DOF, without retuning for a new specimen.

Safety: a DOF beyond its load limit or motion limit, or a specimen failure (the load on a
LOAD DOF falls by ``failure_drop`` of its peak while the motion goes on in the loading
direction), aborts: the command freezes where it is (a safe hold in position) and
``abort_reason`` names the DOF and the limit.
"""
from __future__ import annotations

from importlib import resources
import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import numpy.typing as npt
from pydantic import Field, model_validator, ValidationError

from hexabio_biomech.jcs import JCS_COORDINATES
from hexabio_control.joint_frames import coordinates_for, offset_from_cor_pose
from hexabio_control.protocol.files import protocol_from_dict, read_protocol_file
from hexabio_control.protocol.spec import (
    AXES,
    DEFAULT_LIMITS,
    ProtocolError,
    ProtocolLimits,
    UNITS,
    validation_fields,
)
from hexabio_control.protocol.timeline import Protocol, SetpointStream
from hexabio_core.hardware import (
    FAULT_INVALID_INPUT,
    FAULT_LIMIT,
    FAULT_NONE,
    FAULT_SPECIMEN_FAILURE,
)
from hexabio_core.params import Param, RIG_FILE, Table
from hexabio_core.schema import Positive, StrictModel

# a DOF's mode: hexabio_msgs/LoadControlStatus's MODE_*, named DOF_* here so that they are
# not taken for the legs' MODE_* (LegCommands); tests/test_msgs.py ties them to the message
DOF_POSITION = 0
DOF_LOAD = 1
DOF_UNCONSTRAINED = 2
MODES = {'position': DOF_POSITION, 'load': DOF_LOAD, 'unconstrained': DOF_UNCONSTRAINED}
LOAD_UNITS = ('N', 'N', 'N', 'N*m', 'N*m', 'N*m')

PosVec6 = Annotated[list[Positive], Field(min_length=6, max_length=6)]


class JointLoadParams(StrictModel):
    """Controller parameters (SI; per-DOF lists in [x, y, z, rx, ry, rz] order).

    Defaults (project choices, the thesis's Table 4.2 is not available): the rate is the
    issue's 250 Hz; the compliance bounds span the default ovine FSU's NZ and EZ at 0.3x-3x
    its stiffness; the initial compliance is about its EZ's (a safe start); the noise band
    is ~3 sigma of the filtered load-cell noise at the COR; fixed_gain (the baseline) puts the
    default FSU's elastic-zone loop near 10 1/s.

    The comments on the fields give the measurements behind the defaults.

    Attributes
    ----------
    rate : float
        Control rate, Hz (in lockstep: 250).
    filter_cutoff : float
        2nd-order low-pass of the measured load, Hz, below half the rate.
    adaptive : bool
        Adapt the gain to the tracking: gain = bandwidth * c_hat (c_hat the DOF's on-line
        compliance estimate); false: gain = fixed_gain.
    initial_bandwidth : float
        adaptive: the starting bandwidth, 1/s, in [bandwidth_min, bandwidth_max].
    bandwidth_min, bandwidth_max : float
        adaptive: the least and the greatest bandwidth, 1/s.
    delay_margin : float
        The bandwidth stays below this over the loop delay and the input's age, rad.
    loop_delay : float
        The position loop's and the load filter's lag, and half a cycle, s.
    fixed_gain : list of 6 float
        The gain when not adaptive, (m/s)/N and (rad/s)/(N*m).
    gain_min, gain_max : list of 6 float
        The least and the greatest gain, (m/s)/N and (rad/s)/(N*m).
    sinh_scale : list of 6 float
        The load error where the rate law leaves its linear part, N and N*m.
    boost_margin : float
        The sinh's boost keeps the effective bandwidth below this over the loop delay and
        the input's age, rad.
    max_velocity : list of 6 float
        The commanded rate limit, m/s and rad/s.
    adapt_window : float
        Period of the gain adaptation, s.
    oscillation_window : float
        The noise-band crossings of the error are counted over this, s.
    adapt_up : float
        Bandwidth factor of a lagging DOF, > 1.
    adapt_down : float
        Bandwidth factor of an oscillating DOF, in (0, 1).
    oscillation_crossings : int
        Crossings in oscillation_window that make a DOF oscillating (>= 1).
    noise_band : list of 6 float
        The band of the filtered load-cell noise, N and N*m.
    tolerance : list of 6 float
        A |mean error| above it (no crossing) is a lag, N and N*m.
    feedforward : float
        Weight of the feed-forward c_hat dL/dt, in [0, 2].
    rate_filter : float
        1st-order low-pass of the feedback part of the rate handed to the position loop, Hz.
    compliance_min, compliance_max : list of 6 float
        The least and the greatest compliance estimate, m/N and rad/(N*m).
    compliance_initial : list of 6 float
        The starting compliance estimate, m/N and rad/(N*m), in [compliance_min,
        compliance_max].
    motion_threshold : list of 6 float
        The least motion in a window that is motion, m and rad.
    estimate_load_step : float
        A compliance is observed over a load change of this many noise bands (>= 1).
    estimate_max_time : float
        The longest span a compliance is observed over, s.
    coupling_dofs : list of str
        The free DOFs whose coupling to the LOAD DOF is fitted.
    coupling_forgetting : float
        The coupling fit's forgetting per adapt window, in (0.5, 1).
    coupling_confidence : float
        A stiffness whose standard error is below this fraction of it is used, in (0, 1].
    coupling_step : float
        A coupled motion's ratio moves at most this fraction of its bound a window, in
        (0, 1].
    coupling_span : float
        The ratio is also taken over spans of this many motion thresholds of the LOAD DOF
        (>= 1).
    coupling_smoothing : float
        Smoothing of the ratio over the spans, in (0, 1].
    coupling_max : list of 2 float
        The ratio's bounds: same kind (m/m, rad/rad), translation per rotation (m/rad); a
        rotation per translation is bounded by 1 / the second.
    load_limit : list of 6 float
        Abort beyond this filtered load, N and N*m.
    motion_limit : list of 6 float
        Abort beyond this offset, m and rad.
    failure_drop : float
        A LOAD DOF's fall from its peak load that is a specimen failure, in (0, 1).
    failure_min_load : list of 6 float
        Peaks below this are not judged, N and N*m.
    failure_time : float
        The drop must last this long, the motion going on in the loading direction
        throughout it, s.

    Raises
    ------
    pydantic.ValidationError
        A field out of its range, filter_cutoff not below half the rate, initial_bandwidth
        outside [bandwidth_min, bandwidth_max], gain_min above gain_max, or
        compliance_initial outside [compliance_min, compliance_max].
    """

    rate: Positive = 250.0                     # Hz
    # Hz, 2nd-order low-pass on the measured load. 15 Hz, not 40: the load-cell noise the
    # filter passes between the loop's ~4 Hz crossover and 40 Hz became command jitter that
    # the legs track imperfectly; on a stiff disc under a follower load that is N of axial
    # error (human lumbar draw in flexion under 300 N: true z 0.82 -> 0.47 N RMS)
    filter_cutoff: Positive = 15.0
    adaptive: bool = True
    # adaptive: gain = bandwidth * c_hat (c_hat the DOF's on-line compliance estimate), the
    # bandwidth adapted to the tracking; fixed (adaptive false): gain = fixed_gain
    # bandwidth_max: the loop's delay (250 Hz sampling, the 40 Hz filter, the position
    # loop's ~25 Hz crossover: ~15 ms in all) leaves ~70 deg of phase margin at 25 1/s.
    # Measured on the default FSU: 120 1/s made the stiff axial DOF diverge; 40 1/s let it
    # burst into oscillation entering the elastic zone (20 N peak error at 300 N; 1.6 N at 25)
    initial_bandwidth: Positive = 10.0         # 1/s
    bandwidth_min: Positive = 2.0
    bandwidth_max: Positive = 25.0
    # and never above delay_margin / (loop_delay + the input's measured age): the graph on
    # a loaded host can add tens of ms (an integrator loop keeps 90 deg - bandwidth * delay
    # of phase margin; 0.4 rad leaves ~67 deg). loop_delay: the position loop's lag
    # (~1 / (2 pi 25 Hz)), the load filter's (~sqrt(2) / (2 pi filter_cutoff)) and half a
    # cycle
    delay_margin: Positive = 0.4               # rad
    loop_delay: Positive = 0.0234              # s (a cap of 15 1/s at the graph's delays)
    fixed_gain: PosVec6 = [2e-4, 2e-4, 3e-5, 0.1, 0.05, 0.05]      # (m/s)/N, (rad/s)/(N*m)
    gain_min: PosVec6 = [1e-7, 1e-7, 1e-8, 1e-4, 1e-4, 1e-4]
    gain_max: PosVec6 = [2e-2, 2e-2, 2e-3, 20.0, 20.0, 20.0]
    sinh_scale: PosVec6 = [5.0, 5.0, 20.0, 0.3, 0.3, 0.3]           # N, N*m
    # the sinh's boost of the gain at large errors is bounded so the effective bandwidth
    # (bandwidth x sinh(e/s) / (e/s)) stays below boost_margin / (loop_delay + the input's
    # age): unbounded, a 3 N*m error after a tenfold stiffening made the rate a relay
    # (sinh(10) ~ 1e4, the velocity limit) that rang at ~6 Hz through the load filter's lag
    boost_margin: Positive = 0.8               # rad
    max_velocity: PosVec6 = [5e-3, 5e-3, 2e-3, 0.35, 0.35, 0.35]    # m/s, rad/s
    adapt_window: Positive = 0.04              # s
    # crossings are counted over the last oscillation_window s (several adapt windows): a
    # limit cycle of 60-120 ms, which the loop's delay produces, crosses once per adapt
    # window at most
    oscillation_window: Positive = 0.25        # s
    adapt_up: Annotated[float, Field(gt=1.0, allow_inf_nan=False)] = 1.1
    adapt_down: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.6
    oscillation_crossings: Annotated[int, Field(ge=1)] = 3
    noise_band: PosVec6 = [0.6, 0.6, 0.6, 0.03, 0.03, 0.03]         # N, N*m
    tolerance: PosVec6 = [0.1, 0.1, 0.3, 0.005, 0.005, 0.005]       # N, N*m: |mean error|
    feedforward: Annotated[float, Field(ge=0.0, le=2.0)] = 1.0      # x c_hat dL/dt
    # the rate handed to the position loop with the offset (its velocity feed-forward) is
    # the feed-forward part of the commanded rate plus its feedback part low-passed at
    # rate_filter (1st order): raw, the feedback part carries the filtered load-cell noise
    # times the gain, which the servo's velocity feed-forward turned into leg jitter
    # (measured: 0.25 um of 30 Hz axial jitter, 1-3 N on a stiff disc under a follower
    # load); the offset integrates the whole rate
    rate_filter: Positive = 5.0                # Hz
    # the compliance bounds span the specimen classes of hexabio_sim.specimens.spine_family (a lax
    # cervical NZ ~0.5 rad/(N*m), shear ~3e-4 m/N; a stiff lumbar EZ under a follower load)
    compliance_min: PosVec6 = [2e-7, 2e-7, 2e-8, 5e-4, 5e-4, 2e-4]  # m/N, rad/(N*m)
    compliance_max: PosVec6 = [1e-3, 1e-3, 2e-5, 1.0, 1.0, 1.0]
    compliance_initial: PosVec6 = [2e-5, 2e-5, 1e-6, 0.01, 0.005, 0.003]
    motion_threshold: PosVec6 = [1e-6, 1e-6, 1e-6, 1e-4, 1e-4, 1e-4]  # m, rad per window
    # a LOAD DOF's compliance is observed over the span in which its load changed by
    # estimate_load_step x noise_band (scale-free: a 1.5 N*m test observes as well as a
    # 7.5 N*m one; a fixed 40 ms window saw 0.02 N*m of a 1.5 N*m sine, inside the noise,
    # and read the compliance 3-10x low), at most estimate_max_time s; a lower observation
    # is taken at once (the specimen stiffened: a too-high gain diverges), a higher one
    # half-way in log (a too-low gain only lags)
    estimate_load_step: Annotated[float, Field(ge=1.0, allow_inf_nan=False)] = 3.0
    estimate_max_time: Positive = 1.0          # s
    # an UNCONSTRAINED DOF's load changes with the others' motion (coupling) more than with
    # its own, so its compliance is not observed as a LOAD DOF's is. With one LOAD DOF p, each
    # free DOF i of coupling_dofs fits the two local stiffnesses of its load, dL_i = K_ip dq_p
    # + K_ii dq_i, by exponentially weighted least squares over the adapt windows' increments
    # (forgetting coupling_forgetting a window; the motion low-passed as the load is, so
    # both are seen with the same lag; windows in which neither moved a motion threshold
    # carry no information). Its own feedback and oscillation move it apart from p, which
    # separates the two. From the fit:
    # - its coupled motion r = -K_ip / K_ii per p's, fed forward on p's rate (its feed-
    #   forward part and its feedback part low-passed at rate_filter), while K_ii's standard
    #   error is below coupling_confidence of K_ii. Motions along one line (a free DOF that
    #   only follows) identify K_ip + r K_ii, not the two, and a stiff shear's own motion is
    #   within the noise: then r is the motion it needed to hold its load (what it moved
    #   less its compliance times its load change) per p's over each span in which p moved
    #   coupling_span motion thresholds, smoothed by coupling_smoothing;
    # - its compliance 1 / (K_ii + 2 standard errors), the stiffness's upper bound;
    # - r moves at most coupling_step of its bound a window, the compliance rises at most
    #   adapt_up a window (falls at once): an estimate that turns never throws the DOF.
    # The DOFs fitted so: the shears (a flexion couples anterior shear) and the coupled
    # rotations (lateral bending with axial rotation); z is not (feeding it forward closed
    # a z-rx loop that rang at ~7 Hz, true axial error 0.69 -> 2.7 N)
    coupling_dofs: list[Literal[AXES]] = ['x', 'y', 'rx', 'rz']
    coupling_forgetting: Annotated[float, Field(gt=0.5, lt=1.0)] = 0.95  # per adapt window
    coupling_confidence: Annotated[float, Field(gt=0.0, le=1.0)] = 0.3
    coupling_step: Annotated[float, Field(gt=0.0, le=1.0)] = 0.1
    coupling_span: Annotated[float, Field(ge=1.0, allow_inf_nan=False)] = 30.0  # thresholds
    coupling_smoothing: Annotated[float, Field(gt=0.0, le=1.0)] = 0.5
    coupling_max: Annotated[list[Positive], Field(min_length=2, max_length=2)] = [3.0, 0.05]
    # |r| bounds: [same kind (m/m, rad/rad), translation per rotation (m/rad)]; a rotation
    # per translation is bounded by 1 / the second. A coupled unit's free lateral bending in
    # axial rotation moves up to 1.7x the primary (its LB is the softer: coupled-1-4)
    load_limit: PosVec6 = [400.0, 400.0, 2000.0, 15.0, 15.0, 15.0]  # N, N*m: abort
    motion_limit: PosVec6 = [5e-3, 5e-3, 5e-3, 0.35, 0.35, 0.35]    # m, rad: abort
    failure_drop: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.3     # of the peak load
    failure_min_load: PosVec6 = [20.0, 20.0, 50.0, 1.0, 1.0, 1.0]   # N, N*m: peaks below
    # this are not judged
    failure_time: Positive = 0.05              # s the drop must last, the motion going on
    # in the loading direction throughout it (an oscillation near the loop's ~20 Hz limit
    # reverses within 25 ms: a controller divergence, never a specimen failure)

    @model_validator(mode='after')
    def _ordered(self):
        if not self.filter_cutoff < 0.5 * self.rate:
            raise ValueError('filter_cutoff: must be below half the rate (Nyquist)')
        if not self.bandwidth_min <= self.initial_bandwidth <= self.bandwidth_max:
            raise ValueError('initial_bandwidth: must lie in [bandwidth_min, bandwidth_max]')
        for i, a in enumerate(AXES):
            if not self.gain_min[i] <= self.gain_max[i]:
                raise ValueError(f'gain_min.{a}: must not exceed gain_max')
            if not (self.compliance_min[i] <= self.compliance_initial[i]
                    <= self.compliance_max[i]):
                raise ValueError(f'compliance_initial.{a}: must lie in [compliance_min, '
                                 f'compliance_max]')
        return self


# joint_load_controller's parameters: every JointLoadParams field, read at start-up (a
# per-DOF list is a double array of 6, in [x, y, z, rx, ry, rz] order); JointLoadParams
# checks the rest (positive values, one field against another)
_D = JointLoadParams()
_GAIN = '(m/s)/N, (rad/s)/(N*m)'
_LOAD = 'N, N*m'
_COMPLIANCE = 'm/N, rad/(N*m)'
_ANY = (0.0, math.inf)


def _dofs(name: str, description: str, unit: str) -> Param:
    return Param(name, getattr(_D, name), f'{description} per DOF', unit, _ANY, length=6)


JOINT_LOAD_PARAMS: Table = (
    Param('rate', _D.rate, 'control rate (in lockstep: 250)', 'Hz', (1.0, 10000.0)),
    Param('filter_cutoff', _D.filter_cutoff, '2nd-order low-pass of the measured load, below '
          'half the rate', 'Hz', (0.0, 5000.0)),
    Param('adaptive', _D.adaptive, 'adapt the gain to the tracking (false: fixed_gain)'),
    Param('initial_bandwidth', _D.initial_bandwidth, 'adaptive: the starting bandwidth, in '
          '[bandwidth_min, bandwidth_max]', '1/s', (0.0, 1e4)),
    Param('bandwidth_min', _D.bandwidth_min, 'adaptive: the least bandwidth', '1/s',
          (0.0, 1e4)),
    Param('bandwidth_max', _D.bandwidth_max, 'adaptive: the greatest bandwidth', '1/s',
          (0.0, 1e4)),
    Param('delay_margin', _D.delay_margin, 'the bandwidth stays below this over the loop '
          "delay and the input's age", 'rad', (0.0, 10.0)),
    Param('loop_delay', _D.loop_delay, "the position loop's and the load filter's lag",
          's', (0.0, 10.0)),
    _dofs('fixed_gain', 'the gain when not adaptive', _GAIN),
    _dofs('gain_min', 'the least gain', _GAIN),
    _dofs('gain_max', 'the greatest gain', _GAIN),
    _dofs('sinh_scale', 'the load error where the rate law leaves its linear part', _LOAD),
    Param('boost_margin', _D.boost_margin, "the sinh's boost keeps the effective bandwidth "
          "below this over the loop delay and the input's age", 'rad', (0.0, 10.0)),
    _dofs('max_velocity', 'the commanded rate limit', 'm/s, rad/s'),
    Param('adapt_window', _D.adapt_window, 'period of the gain adaptation', 's',
          (0.0, 100.0)),
    Param('oscillation_window', _D.oscillation_window, 'the noise-band crossings of the '
          'error are counted over this', 's', (0.0, 100.0)),
    Param('adapt_up', _D.adapt_up, 'bandwidth factor of a lagging DOF, > 1', '',
          (1.0, 100.0)),
    Param('adapt_down', _D.adapt_down, 'bandwidth factor of an oscillating DOF, in (0, 1)',
          '', (0.0, 1.0)),
    Param('oscillation_crossings', _D.oscillation_crossings, 'crossings in '
          'oscillation_window that make a DOF oscillating', '', (1, 100000)),
    _dofs('noise_band', 'the band of the filtered load-cell noise', _LOAD),
    _dofs('tolerance', 'a |mean error| above it (no crossing) is a lag', _LOAD),
    Param('feedforward', _D.feedforward, 'weight of the feed-forward c_hat dL/dt', '',
          (0.0, 2.0)),
    Param('rate_filter', _D.rate_filter, "1st-order low-pass of the feedback part of the "
          "rate handed to the position loop", 'Hz', (0.0, 1e4)),
    _dofs('compliance_min', 'the least compliance estimate', _COMPLIANCE),
    _dofs('compliance_max', 'the greatest compliance estimate', _COMPLIANCE),
    _dofs('compliance_initial', 'the starting compliance estimate, in [compliance_min, '
          'compliance_max]', _COMPLIANCE),
    _dofs('motion_threshold', 'the least motion in a window that is motion', 'm, rad'),
    Param('estimate_load_step', _D.estimate_load_step, 'a compliance is observed over a load '
          'change of this many noise bands', '', (1.0, 1e6)),
    Param('estimate_max_time', _D.estimate_max_time, 'the longest span a compliance is '
          'observed over', 's', (0.0, 1e3)),
    Param('coupling_dofs', _D.coupling_dofs, 'the free DOFs whose coupling to the LOAD DOF '
          'is fitted', choices=AXES),
    Param('coupling_forgetting', _D.coupling_forgetting, "the coupling fit's forgetting per "
          'adapt window, in (0.5, 1)', '', (0.5, 1.0)),
    Param('coupling_confidence', _D.coupling_confidence, 'a stiffness whose standard error '
          'is below this fraction of it is used', '', (0.0, 1.0)),
    Param('coupling_step', _D.coupling_step, "a coupled motion's ratio moves at most this "
          'fraction of its bound a window', '', (0.0, 1.0)),
    Param('coupling_span', _D.coupling_span, 'the ratio is also taken over spans of this '
          'many motion thresholds of the LOAD DOF', '', (1.0, 1e9)),
    Param('coupling_smoothing', _D.coupling_smoothing, 'smoothing of the ratio over the '
          'spans', '', (0.0, 1.0)),
    Param('coupling_max', _D.coupling_max, "the ratio's bounds: same kind (m/m, rad/rad), "
          'translation per rotation', 'm/rad', _ANY, length=2),
    _dofs('load_limit', 'abort beyond this filtered load', _LOAD),
    _dofs('motion_limit', 'abort beyond this offset', 'm, rad'),
    Param('failure_drop', _D.failure_drop, "a LOAD DOF's fall from its peak that is a "
          'specimen failure, in (0, 1)', '', (0.0, 1.0)),
    _dofs('failure_min_load', 'peaks below this are not judged', _LOAD),
    Param('failure_time', _D.failure_time, 'the drop must last this long, the motion going '
          'on', 's', (0.0, 100.0)),
)

# the joint_load_controller node's own parameters (JointLoadParams': JOINT_LOAD_PARAMS)
JOINT_LOAD_NODE_PARAMS: Table = (
    RIG_FILE,
    Param('protocol', 'flexion_ry_7p5Nm', 'load protocol YAML file or shipped name'),
    Param('follower_load', -1.0, "compressive follower load; negative: the protocol's", 'N',
          (-1.0, 1e5)),
    Param('stale_timeout', 0.25, 'without a specimen/wrench or pose this long: abort '
          '(shorter gaps hold the command)', 's', (1e-3, 10.0)),
    Param('start_time', 0.5, 'lockstep: simulation time of the trial start (protocol time 0)',
          's', (0.0, 1e6)),
    Param('joint_frames_file', '', "joint frames YAML (the knee's landmarks; a coordinates: "
          'jcs protocol needs it); empty = none'),
    Param('ilc_params_file', '', 'YAML file of ILCParams fields: learn the repeated cycles '
          '(lockstep); empty = no learning'),
)


# --- load protocols ----------------------------------------------------------------------

class ModeSpec(StrictModel):
    """A load protocol's mode per DOF.

    Attributes
    ----------
    x, y, z, rx, ry, rz : {'position', 'load', 'unconstrained'}
        The DOF's mode (default 'unconstrained'; a JCS protocol names its DOFs as in the JCS,
        rewritten onto these slots).
    """

    x: Literal['position', 'load', 'unconstrained'] = 'unconstrained'
    y: Literal['position', 'load', 'unconstrained'] = 'unconstrained'
    z: Literal['position', 'load', 'unconstrained'] = 'unconstrained'
    rx: Literal['position', 'load', 'unconstrained'] = 'unconstrained'
    ry: Literal['position', 'load', 'unconstrained'] = 'unconstrained'
    rz: Literal['position', 'load', 'unconstrained'] = 'unconstrained'

    def codes(self) -> np.ndarray:
        """The modes as DOF_* codes, (6,) int, in [x, y, z, rx, ry, rz] order."""
        return np.array([MODES[getattr(self, a)] for a in AXES], dtype=int)


def _jcs_names_to_slots(data: Any) -> Any:
    """A ``coordinates: jcs`` document with its DOFs rewritten onto the slots x..rz.

    Its DOFs named as in the JCS (modes, primary, each phase's axes) are rewritten onto the
    slots x..rz (the controller's six DOFs).
    """
    if not (isinstance(data, dict) and data.get('coordinates') == 'jcs'):
        return data
    slot = dict(zip(JCS_COORDINATES, AXES))
    out = dict(data)

    def rename(d, where):
        if not isinstance(d, dict):
            return d
        bad = [k for k in d if k not in slot]
        if bad:
            raise ValueError(f'{where}: {bad[0]!r} is not a JCS DOF (one of '
                             f'{", ".join(JCS_COORDINATES)})')
        return {slot[k]: v for k, v in d.items()}
    for key in ('modes', 'start'):
        if key in out:
            out[key] = rename(out[key], key)
    if isinstance(out.get('primary'), str):
        if out['primary'] not in slot:
            raise ValueError(f'primary: {out["primary"]!r} is not a JCS DOF (one of '
                             f'{", ".join(JCS_COORDINATES)})')
        out['primary'] = slot[out['primary']]
    if isinstance(out.get('phases'), list):
        out['phases'] = [dict(ph, axes=rename(ph.get('axes'), f'phases.{k}.axes'))
                         if isinstance(ph, dict) and 'axes' in ph else ph
                         for k, ph in enumerate(out['phases'])]
    return out


class LoadProtocolSpec(StrictModel):
    """A load protocol document (``kind: joint_load``), validated for form.

    Attributes
    ----------
    schema_version : 1
        The document's schema.
    kind : 'joint_load'
        The document's kind.
    name : str
        Non-empty.
    description : str
        Free text (default '').
    coordinates : {'cor', 'jcs'}
        cor: the DOFs are the COR's (x, y, z, rx, ry, rz); jcs: a knee's joint coordinate
        system (JCS_COORDINATES, hexabio_control.joint_frames), named so in the document.
    primary : str
        The axis reports analyse.
    modes : ModeSpec
        The mode per DOF.
    follower_load : float
        N (>= 0); needs z in load or unconstrained mode.
    start : dict of str to float
        POSITION DOFs' start (m, rad; their waveforms are from it): offsets from home for
        cor, absolute JCS values for jcs (the move of move_time goes there from home). Only
        a POSITION DOF has a start.
    move_time : float
        The follower ramp, s (>= 0).
    preconditioning_cycles : int
        Per phase, before its analysed cycles (>= 0).
    phases : list of dict
        protocol.PhaseSpec documents, at least one; an unconstrained DOF takes no waveform.
    """

    schema_version: Literal[1] = 1
    kind: Literal['joint_load']
    name: Annotated[str, Field(min_length=1)]
    description: str = ''
    # cor: the DOFs are the COR's (x, y, z, rx, ry, rz); jcs: a knee's joint coordinate
    # system (JCS_COORDINATES, hexabio_control.joint_frames), named so in the document
    coordinates: Literal['cor', 'jcs'] = 'cor'
    primary: Literal[AXES]                    # the axis reports analyse
    modes: ModeSpec
    follower_load: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] = 0.0  # N
    # POSITION DOFs' start (m, rad; their waveforms are from it): offsets from home for
    # cor, absolute JCS values for jcs (the move of move_time goes there from home)
    start: dict[Literal[AXES], Annotated[float, Field(allow_inf_nan=False)]] = {}
    move_time: Annotated[float, Field(ge=0.0, allow_inf_nan=False)]  # s: follower ramp
    preconditioning_cycles: Annotated[int, Field(strict=True, ge=0)] = 0
    phases: Annotated[list[dict], Field(min_length=1)]  # protocol.PhaseSpec documents

    @model_validator(mode='before')
    @classmethod
    def _jcs_names(cls, data: Any) -> Any:
        return _jcs_names_to_slots(data)

    @model_validator(mode='after')
    def _waveforms_match_modes(self):
        if self.follower_load > 0 and self.modes.z == 'position':
            raise ValueError('follower_load needs z in load or unconstrained mode')
        for a in self.start:
            if getattr(self.modes, a) != 'position':
                raise ValueError(f'start.{a}: only a POSITION DOF has a start (a LOAD one '
                                 f'starts at zero load)')
        for k, ph in enumerate(self.phases):
            for a in (ph.get('axes') or {}):
                if getattr(self.modes, a, None) == 'unconstrained':
                    raise ValueError(f'phases.{k}.axes.{a}: an unconstrained DOF holds zero '
                                     f'load and takes no waveform (make it load or position)')
        return self


class LoadProtocol:
    """A validated load protocol: per-DOF modes and one target Protocol.

    The target Protocol's "offset" is, per DOF, a load (N, N*m) for LOAD/UNCONSTRAINED and a
    motion (m, rad) for POSITION.

    Parameters
    ----------
    spec : LoadProtocolSpec
        The validated document.
    targets : Protocol
        The targets.
    source : str
        Where the document came from (a file's path).

    Attributes
    ----------
    spec, targets, source
        As given.
    name : str
        The protocol's name.
    modes : (6,) ndarray of int
        DOF_* per DOF.
    primary : int
        Index of the axis reports analyse.
    follower_load : float
        N.
    duration : float
        The targets' duration, s.
    coordinates : str
        'cor' or 'jcs'.
    dof_names : tuple of str
        The DOFs' names: AXES, or JCS_COORDINATES for jcs.
    """

    def __init__(self, spec: LoadProtocolSpec, targets: Protocol, source: str):
        self.spec = spec
        self.name = spec.name
        self.source = source
        self.modes = spec.modes.codes()
        self.primary = AXES.index(spec.primary)
        self.follower_load = spec.follower_load
        self.targets = targets
        self.duration = targets.duration
        self.coordinates = spec.coordinates
        self.dof_names = JCS_COORDINATES if spec.coordinates == 'jcs' else AXES

    def summary(self) -> dict:
        """JSON-ready description: the targets' summary, the modes, primary and follower load.

        Returns
        -------
        dict
            Protocol.summary's fields (the targets'), kind, coordinates, modes per DOF name,
            primary (its name) and follower_load (N).
        """
        return {**self.targets.summary(), 'kind': 'joint_load',
                'coordinates': self.coordinates,
                'modes': {n: getattr(self.spec.modes, a) for n, a in zip(self.dof_names, AXES)},
                'primary': self.dof_names[self.primary], 'follower_load': self.follower_load}


def load_protocol_from_dict(data: Any, source: str = '<dict>',
                            load_limit: npt.ArrayLike | None = None,
                            motion_limit: npt.ArrayLike | None = None) -> LoadProtocol:
    """Validate a load protocol document into a LoadProtocol.

    Targets are checked against load_limit (N, N*m; LOAD DOFs) and motion_limit (m, rad;
    POSITION DOFs).

    Parameters
    ----------
    data : Any
        The parsed document (a mapping).
    source : str, optional
        Where it came from, for the messages (a file's path).
    load_limit : (6,) array_like, optional
        N and N*m (default JointLoadParams().load_limit).
    motion_limit : (6,) array_like, optional
        m and rad (default JointLoadParams().motion_limit; a JCS protocol's absolute targets
        are checked from home at the trial, check_jcs_targets).

    Returns
    -------
    LoadProtocol
        The validated protocol.

    Raises
    ------
    ProtocolError
        The document is malformed or beyond the limits; it names the field.
    """
    if not isinstance(data, dict):
        raise ProtocolError(source, [('<top level>', 'must be a mapping')])
    try:
        spec = LoadProtocolSpec.model_validate(data)
    except ValidationError as err:
        raise ProtocolError(source, validation_fields(err)) from None
    p = JointLoadParams()
    L = np.asarray(p.load_limit if load_limit is None else load_limit, dtype=float)
    M = np.asarray(p.motion_limit if motion_limit is None else motion_limit, dtype=float)
    modes = spec.modes.codes()
    if spec.coordinates == 'jcs':  # absolute JCS values: checked from home at the trial
        M = np.array([0.1, 0.1, 0.1, math.pi, math.pi / 2, math.pi])  # (check_jcs_targets)
    limits = ProtocolLimits(tuple(np.where(modes == DOF_POSITION, M, L)),
                            DEFAULT_LIMITS.max_step)
    start = [spec.start.get(a, 0.0) for a in AXES]
    if modes[2] != DOF_POSITION:
        start[2] = -spec.follower_load
    units = tuple(np.where(modes == DOF_POSITION, np.array(UNITS), np.array(LOAD_UNITS)))
    try:
        targets = protocol_from_dict(
            {'schema_version': 1, 'name': spec.name, 'description': spec.description,
             'start_pose': start, 'move_time': spec.move_time,
             'preconditioning_cycles': spec.preconditioning_cycles, 'phases': spec.phases},
            source, limits, units)
    except ProtocolError as err:  # the follower load is the targets' start pose on z
        raise ProtocolError(source, [
            ('follower_load', f'{spec.follower_load:g} N is beyond the z load limit '
                              f'{limits.max_offset[2]:g} N') if f == 'start_pose.2' else (f, m)
            for f, m in err.fields]) from None
    return LoadProtocol(spec, targets, source)


def load_protocol_dir() -> Path:
    """The directory of the shipped load protocols, hexabio_control/load_protocols."""
    return Path(str(resources.files('hexabio_control') / 'load_protocols'))


def available_load_protocols() -> list[str]:
    """Names of the shipped load protocols (load_protocols/NAME.yaml), sorted."""
    return sorted(p.stem for p in load_protocol_dir().glob('*.yaml'))


def load_load_protocol(arg: str | Path, follower_load: float | None = None,
                       **limits) -> LoadProtocol:
    """A LoadProtocol from a file path or a shipped name (load_protocols/NAME.yaml).

    Parameters
    ----------
    arg : str or Path
        A file's path (one ending in .yaml or .yml, or any that exists) or a shipped name.
    follower_load : float, optional
        N, overriding the file's.
    **limits
        load_limit and motion_limit, as load_protocol_from_dict.

    Returns
    -------
    LoadProtocol
        The validated protocol.

    Raises
    ------
    ProtocolError
        No such load protocol, a file that cannot be read, or a document that is malformed
        or beyond the limits.
    """
    path = Path(arg)
    if not (path.suffix in ('.yaml', '.yml') or path.exists()):
        path = load_protocol_dir() / f'{arg}.yaml'
        if not path.exists():
            raise ProtocolError(str(arg), [('<name>', 'no such load protocol; shipped: '
                                            + ', '.join(available_load_protocols()))])
    data = read_protocol_file(path)
    if follower_load is not None and isinstance(data, dict):
        data = dict(data, follower_load=follower_load)
    return load_protocol_from_dict(data, str(path), **limits)


# --- the controller ----------------------------------------------------------------------

_FIT_RIDGE = 1.0  # the stiffness estimates' ridge: one window's motion of one threshold


class JointLoadController:
    """The velocity-based load controller of the module docstring, stepped at params.rate.

    ``start(offset0)`` arms it at the measured offset; each ``update(target, target_rate,
    load, offset)`` takes the protocol's targets (6,) and their rates, the measured load on
    the specimen (6,) and the measured COR offset (6,), and returns the commanded offset
    and its rate (6,) for the position loop. After an abort the command holds and
    ``abort_reason`` says why.

    Parameters
    ----------
    modes : (6,) array_like of int
        DOF_* per DOF.
    params : JointLoadParams, optional
        The controller's parameters (default: the defaults).

    Attributes
    ----------
    p : JointLoadParams
        The parameters.
    modes : (6,) ndarray of int
        DOF_* per DOF.
    dt : float
        Control period, s (1 / p.rate).
    bandwidth : (6,) ndarray
        The adapted bandwidth per DOF, 1/s.
    bandwidth_ceiling : (6,) ndarray
        The bandwidth the adaptation may not rise above, 1/s (inf; CycleLearning sets it).
    bandwidth_cap : float
        delay_margin / (loop_delay + the input's age), at most bandwidth_max, 1/s.
    compliance : (6,) ndarray
        The on-line compliance estimate c_hat, m/N and rad/(N*m).
    gain : (6,) ndarray
        The gain g, (m/s)/N and (rad/s)/(N*m).
    q_cmd : (6,) ndarray
        The commanded offset, m and rad.
    u : (6,) ndarray
        The commanded rate, m/s and rad/s.
    rate_out : (6,) ndarray
        The rate handed to the position loop, m/s and rad/s.
    load_filtered : (6,) ndarray
        The low-passed measured load, N and N*m.
    error : (6,) ndarray
        The load error of the free DOFs, N and N*m (0 on POSITION DOFs).
    coupling : (6, 6) ndarray
        r[i, j]: free DOF i's motion per LOAD DOF j's.
    active : bool
        Started and not aborted.
    abort_reason : str
        Why it aborted ('' until it does).
    abort_code : int
        The abort as data: a hexabio_core.hardware FAULT_*.
    gain_changes : int
        The adaptation's changes of a free DOF's gain, counted per DOF and window.

    Raises
    ------
    ValueError
        ``modes`` is not 6 of the DOF_* codes.
    """

    def __init__(self, modes: npt.ArrayLike, params: JointLoadParams | None = None):
        self.p = params or JointLoadParams()
        p = self.p
        self.modes = np.asarray(modes, dtype=int).copy()
        if self.modes.shape != (6,) or not np.isin(self.modes, list(MODES.values())).all():
            raise ValueError(f'modes must be 6 of {sorted(MODES.values())}, got {modes!r}')
        self.dt = 1.0 / p.rate
        self._free = self.modes != DOF_POSITION
        self._load_dof = self.modes == DOF_LOAD
        self._uncon = self.modes == DOF_UNCONSTRAINED
        self._rate_a = 1.0 - math.exp(-2.0 * math.pi * p.rate_filter * self.dt)
        self._est_dL = p.estimate_load_step * np.array(p.noise_band)
        self._n_est_max = max(1, int(round(p.estimate_max_time / p.adapt_window)))
        rot = np.arange(6) >= 3  # |r| bounds per (free i, load j) pair, coupling_max
        same = rot[:, None] == rot[None, :]
        self._rmax = np.where(same, p.coupling_max[0],
                              np.where(~rot[:, None] & rot[None, :], p.coupling_max[1],
                                       1.0 / p.coupling_max[1]))
        fed = np.isin(AXES, p.coupling_dofs)
        self._ff_pairs = (self._uncon & fed)[:, None] & self._load_dof[None, :]
        # one LOAD DOF only: with several moving together their shares are not separable
        single = np.count_nonzero(self._load_dof) == 1 and self._ff_pairs.any()
        self._ff_j = int(np.argmax(self._load_dof)) if single else None
        self._c0 = np.array(p.compliance_initial)
        self._dq_min = np.array(p.motion_threshold)
        self._gmin, self._gmax = np.array(p.gain_min), np.array(p.gain_max)
        self._s = np.array(p.sinh_scale)
        self._vmax = np.array(p.max_velocity)
        self._band = np.array(p.noise_band)
        self._tol = np.array(p.tolerance)
        self._cmin, self._cmax = np.array(p.compliance_min), np.array(p.compliance_max)
        self._Lmax, self._Qmax = np.array(p.load_limit), np.array(p.motion_limit)
        self._fmin = np.array(p.failure_min_load)
        self._nwin = max(2, int(round(p.adapt_window * p.rate)))
        self._nhist = max(1, int(round(p.oscillation_window / p.adapt_window)))
        A = np.vander(np.arange(self._nwin, dtype=float), 2)  # a window's linear trend
        self._detrend = A @ np.linalg.pinv(A)
        self._age_decay = math.exp(-self.dt / 2.0)  # the measured input age forgets in ~2 s
        # 2nd-order Butterworth low-pass (bilinear, prewarped), direct form II transposed
        # scipy.signal (~0.5 s): on use, the load protocols' readers need none of it
        from scipy.signal import butter
        b, a = butter(2, p.filter_cutoff, fs=p.rate)
        self._b, self._a = b, a
        self.reset()

    def reset(self) -> None:
        """Return to the state before start: inactive, the initial gains, no abort."""
        # per DOF, the bandwidth the adaptation may not rise above (it falls on an
        # oscillation and regains up to it): a learning layer on top (CycleLearning) sets it
        # to the loop's bandwidth when learning starts, so that the loop the correction is
        # learned on does not speed up as its error shrinks (ILC's premise: the same loop
        # every cycle)
        self.bandwidth_ceiling = np.full(6, np.inf)
        self.bandwidth = np.full(6, self.p.initial_bandwidth)
        self._age = self.dt
        self.bandwidth_cap = self._cap()
        self.compliance = self._c0.copy()
        self.gain = self._gain()
        self.q_cmd = np.zeros(6)
        self.u = np.zeros(6)
        self.rate_out = np.zeros(6)
        self._fb_rate = np.zeros(6)  # the feedback part of the rate, low-passed
        self.load_filtered = np.zeros(6)
        self.error = np.zeros(6)
        self._z1 = self._z2 = None
        self._k = 0
        self._sum_e = np.zeros(6)
        self._side = np.zeros(6)
        self._crossings = np.zeros(6, dtype=int)
        self._history = np.zeros((self._nhist, 6), dtype=int)  # crossings per past window
        self._seen = np.zeros((self._nhist, 6), dtype=int)  # the same, never cleared by a cut
        self._wq = np.zeros((self._nwin, 6))  # this window's offsets and loads
        self._wL = np.zeros((self._nwin, 6))
        self._hk = 0
        self._anchor_L = self._anchor_q = None  # (6, 6): row j, DOF j's estimate span start
        self._anchor_age = np.zeros(6, dtype=int)  # windows since
        self.coupling = np.zeros((6, 6))  # r[i, j]: free DOF i's motion per LOAD DOF j's
        # per free DOF i: the fit [K_ip, K_ii] (scaled by the motion thresholds and noise
        # bands), the weighted sums of the regressors' products and of regressor times load
        self._fit_K = np.zeros((6, 2))
        self._fit_S = np.zeros((6, 2, 2))
        self._fit_b = np.zeros((6, 2))
        self._fit_e2 = np.ones(6)  # the fit's mean square residual (scaled)
        self._fit_se = np.full(6, np.inf)  # K_ii's standard error (scaled)
        self._fit_q = self._fit_L = None  # the last window's filtered motion and load
        self._r_span = np.zeros(6)  # the free DOFs' ratios over motion spans
        self._span_q = self._span_L = None  # the span's start
        self._zq1 = self._zq2 = None  # the motion's filter state
        self._peak = np.zeros(6)
        self._peak_q = np.zeros(6)
        self._drop_time = np.zeros(6)
        self._drop_q = np.zeros(6)  # the furthest motion (loading sense) during a drop
        self.active = False
        self.abort_reason = ''
        self.abort_code = FAULT_NONE  # the abort as data: a hexabio_core.hardware FAULT_*
        self.gain_changes = 0

    def start(self, offset0: npt.ArrayLike) -> None:
        """Reset and arm the controller at the measured offset.

        Parameters
        ----------
        offset0 : (6,) array_like
            The measured offset, m and rad: the first commanded offset.
        """
        self.reset()
        self.q_cmd = np.array(offset0, dtype=float)
        self.active = True

    def abort(self, reason: str, code: int = FAULT_LIMIT) -> None:
        """Stop where the command is (a safe hold); ``reason`` and ``code`` (FAULT_*) say why.

        Only the first abort of a run is kept.

        Parameters
        ----------
        reason : str
            Why, for ``abort_reason``.
        code : int, optional
            A hexabio_core.hardware FAULT_*, for ``abort_code`` (default FAULT_LIMIT).
        """
        if self.active:
            self.active = False
            self.abort_reason = reason
            self.abort_code = code
            self.u[:] = 0.0
            self.rate_out[:] = 0.0

    def _filter(self, L: np.ndarray) -> np.ndarray:
        y, self._z1, self._z2 = self._lowpass(L, self._z1, self._z2)
        return y

    def _lowpass(self, x: np.ndarray, z1, z2):
        b, a = self._b, self._a
        if z1 is None:  # start at steady state on the first sample
            return x.copy(), x * (b[1] + b[2] - a[1] - a[2]), x * (b[2] - a[2])
        y = b[0] * x + z1
        return y, b[1] * x - a[1] * y + z2, b[2] * x - a[2] * y

    def update(self, target: np.ndarray, target_rate: np.ndarray, load: np.ndarray,
               offset: np.ndarray, input_age: float | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
        """One control step: the commanded offset and its rate for the position loop.

        A growing input age lowers the bandwidth cap (see JointLoadParams.delay_margin). A
        non-finite load or offset, a DOF beyond its limit or a specimen failure aborts;
        while inactive the command holds.

        Parameters
        ----------
        target : (6,) ndarray
            The protocol's targets: loads, N and N*m (LOAD, UNCONSTRAINED), or offsets, m
            and rad (POSITION).
        target_rate : (6,) ndarray
            Their rates, per s.
        load : (6,) ndarray
            The measured load on the specimen, N and N*m.
        offset : (6,) ndarray
            The measured offset, m and rad.
        input_age : float, optional
            How old the load and pose are, s (default one cycle).

        Returns
        -------
        q_cmd : (6,) ndarray
            The commanded offset, m and rad.
        rate : (6,) ndarray
            Its rate, m/s and rad/s (0 while inactive).
        """
        age = self.dt if input_age is None else max(float(input_age), 0.0)
        self._age = max(age, self._age * self._age_decay)  # slow to forget a late sample
        self.bandwidth_cap = self._cap()
        if not self.active:
            return self.q_cmd, np.zeros(6)
        if not (np.isfinite(load).all() and np.isfinite(offset).all()):
            self.abort('non-finite load or pose: ' + ', '.join(
                f'{a}' for i, a in enumerate(AXES)
                if not (math.isfinite(load[i]) and math.isfinite(offset[i]))),
                FAULT_INVALID_INPUT)
            return self.q_cmd, np.zeros(6)
        Lf = self._filter(load)
        self.load_filtered = Lf
        if self._ff_j is not None:  # the motion as the load is seen, for the estimates
            self._q_filtered, self._zq1, self._zq2 = self._lowpass(offset, self._zq1,
                                                                   self._zq2)
        if self._check_limits(load, offset):
            return self.q_cmd, np.zeros(6)
        free = self._free
        e = np.where(free, target - Lf, 0.0)
        self.error = e
        s = self._s
        u = self.gain * s * np.sinh(np.clip(e / s, -20.0, 20.0))
        # the boost's bound: |u| <= gain e (boost_margin / delay) / bandwidth (JointLoadParams)
        boost_cap = self.p.boost_margin / (self.p.loop_delay + self._age)
        boost = np.maximum(boost_cap / np.maximum(np.minimum(self.bandwidth, self.bandwidth_cap),
                                                  1e-9), 1.0)
        lim = np.minimum(self.gain * np.abs(e) * boost, self._vmax)
        np.clip(u, -lim, lim, out=u)
        ff = self.p.feedforward * self.compliance * target_rate
        u += ff
        np.clip(u, -self._vmax, self._vmax, out=u)
        if self._ff_pairs.any():  # the free DOFs' coupled motion, per LOAD DOF rate (its
            # feed-forward part and its feedback part low-passed as the servo's rate is:
            # the raw feedback's noise would become the free DOFs' jitter)
            coupled = self.coupling @ np.where(self._load_dof, ff + self._fb_rate, 0.0)
            u += coupled
            ff += coupled
            np.clip(u, -self._vmax, self._vmax, out=u)
        u = np.where(free, u, target_rate)
        self.u = u
        self.q_cmd = np.where(free, self.q_cmd + u * self.dt, target)
        fb = self._fb_rate + self._rate_a * (u - ff - self._fb_rate)
        self._fb_rate = fb
        self.rate_out = np.where(free, np.clip(ff + fb, -self._vmax, self._vmax), u)
        self._adapt(e, Lf, offset)
        self._check_failure(Lf, offset, target)
        return self.q_cmd, self.rate_out

    def _check_limits(self, load: np.ndarray, offset: np.ndarray) -> bool:
        over_L = np.abs(self.load_filtered) > self._Lmax
        over_q = np.abs(offset) > self._Qmax
        if over_L.any() or over_q.any():
            i = int(np.argmax(over_L)) if over_L.any() else int(np.argmax(over_q))
            osc = (self._history.sum(axis=0) + self._crossings)[i] >= 2
            cause = 'controller divergence: ' if osc and self._free[i] else ''
            if over_L.any():
                self.abort(f'{cause}load limit on {AXES[i]}: |{self.load_filtered[i]:.4g}| > '
                           f'{self._Lmax[i]:.4g} {LOAD_UNITS[i]}'
                           + (' while its load error oscillates' if cause else ''))
            else:
                self.abort(f'motion limit on {AXES[i]}: |{offset[i]:.4g}| > '
                           f'{self._Qmax[i]:.4g} {"m" if i < 3 else "rad"}')
            return True
        return False

    def _adapt(self, e: np.ndarray, Lf: np.ndarray, q: np.ndarray) -> None:
        band = self._band
        self._sum_e += e
        side = np.where(e > band, 1.0, np.where(e < -band, -1.0, 0.0))
        crossed = (side != 0) & (self._side != 0) & (side != self._side)
        self._crossings += crossed
        self._side = np.where(side != 0, side, self._side)
        if self._anchor_L is None:
            self._anchor_L, self._anchor_q = np.tile(Lf, (6, 1)), np.tile(q, (6, 1))
        self._wq[self._k] = q
        self._wL[self._k] = Lf
        self._k += 1
        if self._k < self._nwin:
            return
        self._estimate(Lf, q)
        self._history[self._hk % self._nhist] = self._crossings
        self._seen[self._hk % self._nhist] = self._crossings
        self._hk += 1
        crossings = self._history.sum(axis=0)
        osc = crossings >= self.p.oscillation_crossings
        if self.p.adaptive:
            self._history[:, osc] = 0  # one cut per oscillation seen
            # a lag: no crossing at all over the oscillation window (a cut clears the
            # crossings it counted, not what was seen: a ~10 Hz oscillation's half period
            # outlasts one window, which then read as a lag and undid the cut)
            up = (self._seen.sum(axis=0) == 0) & (np.abs(self._sum_e / self._k) > self._tol)
            bw = np.where(osc, self.bandwidth * self.p.adapt_down,
                          np.where(up, self.bandwidth * self.p.adapt_up, self.bandwidth))
            bw = np.clip(bw, self.p.bandwidth_min, max(self.p.bandwidth_min, self.bandwidth_cap))
            bw = np.minimum(bw, np.maximum(self.bandwidth_ceiling, self.p.bandwidth_min))
            # an UNCONSTRAINED DOF that oscillates shows its own small-signal compliance:
            # in its own limit cycle its motion is its own, not the coupling's, so the
            # window's detrended motion over its detrended load bounds its compliance from
            # above (a stiff unit's sticking hysteresis rang its rx, rz loops at ~10 Hz, the
            # delay's phase crossover, on an initial compliance 5-10x its own)
            floor = self._uncon & osc
            if floor.any():
                qd = self._wq - self._detrend @ self._wq
                Ld = self._wL - self._detrend @ self._wL
                c_osc = np.ptp(qd, axis=0) / np.maximum(np.ptp(Ld, axis=0), band)
                self.compliance = np.where(floor, np.clip(np.minimum(self.compliance, c_osc),
                                                          self._cmin, self._cmax),
                                           self.compliance)
            # and regains it, up to its initial one, when it lags at the bandwidth's cap (a
            # transient's bound otherwise stayed: a lumbar draw's rx then lagged the coupled
            # motion through axial rotation's neutral zone, 0.042 N*m)
            regain = (self._uncon & up & (self.bandwidth >= self.bandwidth_cap)
                      & (self.compliance < self._c0))
            self.compliance = np.where(regain, np.minimum(self.compliance * self.p.adapt_up,
                                                          self._c0), self.compliance)
            self.gain_changes += int(np.count_nonzero(((bw != self.bandwidth) | floor
                                                       | regain) & self._free))
            self.bandwidth = bw
        self.gain = self._gain()
        self._k = 0
        self._sum_e[:] = 0.0
        self._crossings[:] = 0

    def _estimate(self, Lf: np.ndarray, q: np.ndarray) -> None:
        """A LOAD DOF's compliance, and the free DOFs' coupled-motion ratios, over a span.

        The span is the one in which its load changed by estimate_load_step noise bands
        (JointLoadParams).
        """
        self._anchor_age += 1
        d = np.arange(6)
        dL = Lf - self._anchor_L[d, d]
        dq = q - self._anchor_q[d, d]
        done = np.abs(dL) >= self._est_dL
        moved = self._load_dof & done & (np.abs(dq) > self._dq_min)
        c_obs = dq / np.where(dL == 0.0, 1.0, dL)
        upd = moved & (c_obs > 0)
        if upd.any():  # lower at once (stiffening), higher half-way in log (lag only)
            c_new = np.clip(np.where(upd, c_obs, 1.0), self._cmin, self._cmax)
            c_up = np.sqrt(self.compliance * c_new)
            self.compliance = np.where(upd, np.where(c_new < self.compliance, c_new, c_up),
                                       self.compliance)
        if self._ff_j is not None:
            self._estimate_coupling(Lf, q)
        reset = done | (self._anchor_age >= self._n_est_max)
        if reset.any():
            self._anchor_L[reset] = Lf
            self._anchor_q[reset] = q
            self._anchor_age[reset] = 0

    def _estimate_coupling(self, Lf: np.ndarray, q: np.ndarray) -> None:
        """Fit the fed-forward free DOFs' local stiffnesses [K_ip, K_ii] and their ratios r.

        The stiffnesses to the one LOAD DOF p and their own motion, by weighted least
        squares over this window's increments of the filtered motion and load; from them
        the coupled-motion ratios r = -K_ip / K_ii and the free DOFs' own compliances; r
        over motion spans where the fit does not separate K_ip from K_ii
        (JointLoadParams.coupling_forgetting).
        """
        j, qf = self._ff_j, self._q_filtered
        rows = self._ff_pairs[:, j]
        if self._fit_q is None:
            self._fit_q, self._fit_L = qf.copy(), Lf.copy()
            self._span_q, self._span_L = q.copy(), Lf.copy()
            return
        dqs = q - self._span_q
        if abs(dqs[j]) >= self.p.coupling_span * self._dq_min[j]:
            need = dqs - self.compliance * (Lf - self._span_L)
            # a coupled motion within a few motion thresholds is noise: no coupling
            r = np.where(np.abs(need) > 3.0 * self._dq_min, need / dqs[j], 0.0)
            self._r_span += self.p.coupling_smoothing * (r - self._r_span)
            self._span_q, self._span_L = q.copy(), Lf.copy()
        dq = (qf - self._fit_q) / self._dq_min  # scaled: motion thresholds, noise bands
        dL = (Lf - self._fit_L) / self._band
        self._fit_q, self._fit_L = qf.copy(), Lf.copy()
        x = np.stack([np.full(6, dq[j]), dq], axis=1)  # row i's regressor [dq_p, dq_i]
        upd = rows & ((abs(dq[j]) > 1.0) | (np.abs(dq) > 1.0))
        if upd.any():
            # exponentially weighted least squares in information form, a ridge towards
            # the last estimate: the direction the motions do not excite (dq_i = r dq_p)
            # keeps its estimate instead of winding up
            lam, w = self.p.coupling_forgetting, upd[:, None]
            res = dL - np.einsum('ij,ij->i', x, self._fit_K)
            self._fit_e2 = np.where(upd, lam * self._fit_e2 + (1.0 - lam) * res ** 2,
                                    self._fit_e2)
            S = np.where(w[:, :, None], lam * self._fit_S + x[:, :, None] * x[:, None, :],
                         self._fit_S)
            b = np.where(w, lam * self._fit_b + x * dL[:, None], self._fit_b)
            A = S + _FIT_RIDGE * np.eye(2)
            rhs = b + _FIT_RIDGE * self._fit_K
            det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
            K0 = (A[:, 1, 1] * rhs[:, 0] - A[:, 0, 1] * rhs[:, 1]) / det
            K1 = (A[:, 0, 0] * rhs[:, 1] - A[:, 1, 0] * rhs[:, 0]) / det
            self._fit_K = np.where(w, np.stack([K0, K1], axis=1), self._fit_K)
            self._fit_S, self._fit_b = S, b
            self._fit_se = np.where(upd, np.sqrt(self._fit_e2 * A[:, 0, 0] / det),
                                    self._fit_se)
        Ks, se = self._fit_K[:, 1], self._fit_se
        ok = rows & (Ks > 0.0) & (se < self.p.coupling_confidence * Ks)
        K_ip = self._fit_K[:, 0] * self._band / self._dq_min[j]
        r = np.where(ok, -K_ip / np.where(ok, Ks * self._band / self._dq_min, 1.0),
                     self._r_span)
        rmax, step = self._rmax[:, j], self.p.coupling_step * self._rmax[:, j]
        r = np.clip(np.clip(r, -rmax, rmax), self.coupling[:, j] - step,
                    self.coupling[:, j] + step)
        self.coupling[rows, j] = r[rows]
        # the compliance: 1 / (K_ii + 2 standard errors), the stiffness's upper bound (so
        # never the higher compliance, which would make the gain too high); a K_ii that is
        # poorly known (a free DOF in its neutral zone: small and noisy) still shows that
        # the DOF is softer than its bound
        known = rows & np.isfinite(se)  # (the others' se is inf: their c is discarded)
        if known.any():
            K_hi = (np.maximum(Ks, 0.0) + 2.0 * se) * self._band / self._dq_min
            c = np.minimum(np.clip(1.0 / K_hi, self._cmin, self._cmax),
                           self.compliance * self.p.adapt_up)
            self.compliance = np.where(known, c, self.compliance)

    def _cap(self) -> float:
        return min(self.p.bandwidth_max, self.p.delay_margin / (self.p.loop_delay + self._age))

    def _gain(self) -> np.ndarray:
        if not self.p.adaptive:
            return np.array(self.p.fixed_gain)
        bw = np.minimum(self.bandwidth, self.bandwidth_cap)
        return np.clip(bw * self.compliance, self._gmin, self._gmax)

    def _check_failure(self, Lf: np.ndarray, q: np.ndarray, target: np.ndarray) -> None:
        """Abort on a specimen failure: a LOAD DOF whose load fell while its motion went on.

        A LOAD DOF whose load fell by failure_drop of its peak (same sign), and short of its
        target by as much, while its motion went on past the motion at the peak: the
        specimen gave way (a load that falls with its target, as a gait profile's AP force
        does while the joint's coupled motion goes on, is not a failure).
        """
        load_dof = self.modes == DOF_LOAD
        sgn = np.sign(Lf)
        bigger = load_dof & (np.abs(Lf) > np.abs(self._peak))
        same = np.sign(self._peak) == sgn
        self._peak = np.where(bigger | ~same & load_dof & (np.abs(Lf) > self._fmin),
                              Lf, self._peak)
        self._peak_q = np.where(bigger, q, self._peak_q)
        ahead = np.sign(self._peak) * q  # the motion in the loading sense
        drop = (load_dof & (np.abs(self._peak) > self._fmin) & same
                & (np.abs(Lf) < (1.0 - self.p.failure_drop) * np.abs(self._peak))
                & (np.sign(self._peak) * (target - Lf) > self.p.failure_drop
                   * np.abs(self._peak))
                & (ahead > np.sign(self._peak) * self._peak_q))
        # the motion must go on, never back by more than the motion threshold, throughout
        # the drop: a control transient or an oscillation moves back and forth
        going_on = ahead > self._drop_q - self._dq_min
        drop &= going_on | (self._drop_time == 0.0)
        self._drop_q = np.where(drop, np.where(self._drop_time == 0.0, ahead,
                                               np.maximum(self._drop_q, ahead)), 0.0)
        self._drop_time = np.where(drop, self._drop_time + self.dt, 0.0)
        failed = self._drop_time >= self.p.failure_time
        if failed.any():
            i = int(np.argmax(failed))
            self.abort(f'specimen failure on {AXES[i]}: load fell from {self._peak[i]:.4g} to '
                       f'{Lf[i]:.4g} {LOAD_UNITS[i]} while the motion went on',
                       FAULT_SPECIMEN_FAILURE)


class CycleLearning:
    """Iterative learning control (hexabio_control.ilc) of a load protocol's repeated cycles.

    On top of the joint load controller: the protocol's phase with the most analysed cycles
    (two at least) is learned, cycle by cycle from its first analysed one (its
    preconditioning cycles settle the specimen and the loop first); during a cycle the LOAD
    DOFs' targets (and their rates) carry the correction learned from the cycles before,
    and at its end the cycle's error (the target without the correction against the
    measured load) updates it. The correction is clipped to the controller's load limits.

    Parameters
    ----------
    lp : LoadProtocol
        The load protocol.
    params : JointLoadParams
        The controller's parameters (its load_limit clips the correction).
    ilc_params : ILCParams
        The learning's parameters (its ``dofs``: the LOAD DOFs that learn, None: all).

    Attributes
    ----------
    phase : PhaseTiming
        The phase learned.
    n_cycles : int
        Its analysed cycles.
    mask : (6,) ndarray of bool
        The DOFs that learn.
    ilc : IterativeLearning
        The learning, in the load's units (N, N*m).

    Raises
    ------
    ValueError
        No phase repeats an analysed cycle, or an ilc dof is not a LOAD DOF.
    """

    def __init__(self, lp: LoadProtocol, params: JointLoadParams, ilc_params):
        from hexabio_control.ilc import IterativeLearning  # scipy.signal (~0.5 s): on use
        phase = max(lp.targets.phases, key=lambda p: p.cycles)
        if phase.cycles < 2:
            raise ValueError(f'ilc: the protocol {lp.name} repeats no analysed cycle (its '
                             f'phases have one each): nothing to learn')
        self.phase, self.n_cycles = phase, phase.cycles
        self._first = phase.motion_start + phase.preconditioning_cycles * phase.period
        self.mask = lp.modes == DOF_LOAD
        if ilc_params.dofs is not None:
            names = list(lp.dof_names)
            bad = [d for d in ilc_params.dofs if d not in names
                   or lp.modes[names.index(d)] != DOF_LOAD]
            if bad:
                raise ValueError(f'ilc dofs: {bad[0]!r} is not a LOAD DOF of {lp.name} (its '
                                 f'LOAD DOFs: {[n for n, m in zip(names, self.mask) if m]})')
            self.mask = np.isin(names, ilc_params.dofs)
        self.ilc = IterativeLearning(ilc_params, self.mask, phase.period,
                                     np.asarray(params.load_limit, dtype=float),
                                     units=LOAD_UNITS)
        self._cycle = -1
        self._rows: list[tuple] = []

    def update(self, tp: float, target: np.ndarray, rate: np.ndarray, load: np.ndarray,
               offset: np.ndarray, ctl: JointLoadController | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
        """The learned target and rate at protocol time tp, given the protocol's.

        From the first learned cycle on, ctl's learned DOFs do not raise their bandwidth
        above what it was then: the loop the correction is learned on stays.

        Parameters
        ----------
        tp : float
            Protocol time, s.
        target : (6,) ndarray
            The protocol's targets, N and N*m (LOAD) or m and rad.
        rate : (6,) ndarray
            Their rates, per s.
        load : (6,) ndarray
            The measured load on the specimen, N and N*m.
        offset : (6,) ndarray
            The measured offset, m and rad.
        ctl : JointLoadController, optional
            The controller whose bandwidth is held.

        Returns
        -------
        target : (6,) ndarray
            The target with the learned correction.
        rate : (6,) ndarray
            Its rate, per s.
        """
        ph = self.phase
        c = int(math.floor((tp - self._first) / ph.period)) if tp >= self._first else -1
        if c != self._cycle:
            self._finish()
            self._cycle = c if 0 <= c < self.n_cycles else -1
            if ctl is not None and self._cycle >= 1:
                ctl.bandwidth_ceiling = np.where(self.mask & np.isinf(ctl.bandwidth_ceiling),
                                                 ctl.bandwidth, ctl.bandwidth_ceiling)
        if self._cycle < 0:
            return target, rate
        t_phase = tp - self._first - c * ph.period
        self._rows.append((t_phase, target.copy(), np.where(self.mask, load, offset)))
        return (target + self.ilc.correction(t_phase, target),
                rate + self.ilc.correction_rate(t_phase))

    def _finish(self) -> None:
        """The cycle that ran learns; one cut short (an abort, the trial's end) does not."""
        rows, self._rows = self._rows, []
        if self._cycle < 0 or len(rows) < self.ilc.params.min_samples:
            return
        t = np.array([r[0] for r in rows])
        if self.phase.period - t[-1] > self.ilc.params.max_gap * self.phase.period:
            return
        self.ilc.end_cycle(t, np.array([r[1] for r in rows]), np.array([r[2] for r in rows]))

    def summary(self) -> dict:
        """Finish the cycle that ran (it learns unless cut short) and account for the learning.

        Returns
        -------
        dict
            phase (its name), cycles (its analysed cycles) and IterativeLearning.summary's
            fields.
        """
        self._finish()
        self._cycle = -1
        return {'phase': self.phase.name, 'cycles': self.n_cycles, **self.ilc.summary()}


def position_targets(lp: LoadProtocol, coords) -> tuple[np.ndarray, Protocol]:
    """Home on the POSITION DOFs and the target protocol whose move starts there.

    A JCS protocol's POSITION targets are absolute JCS values, the controller's offsets are
    from home: its targets less home on those DOFs (zeros for the COR's coordinates), and
    the target protocol whose move starts at home.

    Parameters
    ----------
    lp : LoadProtocol
        The load protocol.
    coords : CorCoordinates or JcsCoordinates
        Its coordinates (a JcsCoordinates' q_home).

    Returns
    -------
    home : (6,) ndarray
        Home on the POSITION DOFs, m and rad (zeros for the COR's coordinates), 0 on the
        others.
    targets : Protocol
        The target protocol whose move starts at home.
    """
    home = np.where(lp.modes == DOF_POSITION, getattr(coords, 'q_home', np.zeros(6)), 0.0)
    return home, (lp.targets.with_initial_offset(home) if home.any() else lp.targets)


def check_jcs_targets(lp: LoadProtocol, coords, params: JointLoadParams | None, rig=None,
                      dt: float = 0.01) -> None:
    """Check a JCS trial's POSITION targets before it moves.

    Its POSITION targets from this joint's home within the controller's motion limits
    (params given), and (rig given) the COR poses they ask for (the free DOFs at home)
    inside the rig's workspace.

    Parameters
    ----------
    lp : LoadProtocol
        The load protocol.
    coords : JcsCoordinates
        Its coordinates on the rig.
    params : JointLoadParams or None
        The controller's motion_limit (None: not checked).
    rig : hexabio_kinematics.Rig, optional
        The rig whose workspace is checked (None: not checked).
    dt : float, optional
        Sample period of the targets, s.

    Raises
    ------
    ProtocolError
        Naming the DOF, the time and the limit.
    """
    home, targets = position_targets(lp, coords)
    held = lp.modes == DOF_POSITION
    t = np.arange(0.0, lp.duration + dt, dt)
    q = np.where(held, targets.sample(t).offset - home, 0.0)
    over = np.abs(q) > (np.inf if params is None else np.asarray(params.motion_limit))
    if over.any():
        k, i = np.argwhere(over)[0]
        raise ProtocolError(lp.source, [(f'phases.axes.{lp.dof_names[i]}', (
            f'{q[k, i]:.4g} {UNITS[i]} from the joint\'s home at t = {t[k]:.2f} s, beyond '
            f'the motion limit +-{params.motion_limit[i]:g} {UNITS[i]}'))])
    if rig is None:
        return
    # hexabio_kinematics (numba kernels, ~0.5 s): on use, the protocols' readers need none
    from hexabio_kinematics.workspace import violated
    T_home_cor = rig.T_home @ rig.T_platform_cor
    for k in range(0, len(t), max(1, int(round(0.1 / dt)))):
        bad = violated(rig, offset_from_cor_pose(T_home_cor, coords.cor_pose(q[k])))
        if bad:
            i = int(np.argmax(np.abs(q[k]) * held))
            raise ProtocolError(lp.source, [(f'phases.axes.{lp.dof_names[i]}', (
                f'{coords.absolute(q[k])[i]:.4g} {UNITS[i]} at t = {t[k]:.2f} s needs a '
                f'pose outside the rig\'s workspace ({bad[0]})'))])


HOLD_AFTER_ABORT = 0.5  # s a joint load trial goes on holding after an abort


def abort_end_step(clock, t0: float, abort_time: float,
                   hold: float = HOLD_AFTER_ABORT) -> int:
    """The last step of a trial whose load control aborted: the first step ``hold`` s later.

    Parameters
    ----------
    clock : hexabio_core.lockstep.StepClock
        The step grid.
    t0 : float
        The trial start, s of simulation time.
    abort_time : float
        Protocol time of the abort, s.
    hold : float, optional
        How long the trial goes on holding, s (default HOLD_AFTER_ABORT).

    Returns
    -------
    int
        The step.
    """
    k = max(int((t0 + abort_time) / clock.dt) - 2, 0)
    while clock.time(k) - t0 < abort_time + hold:
        k += 1
    return k


class LoadStep:
    """The joint_load_controller cycle, as the node (lockstep) and the offline runner run it.

    On each due state (hexabio_core.lockstep.LOAD_SETPOINT) the load on the specimen and the
    COR pose of that state make a platform setpoint, stamped with the state's time and used
    by leg_servo from the next step on.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig.
    lp : LoadProtocol
        The load protocol.
    params : JointLoadParams
        The controller's parameters.
    clock : hexabio_core.lockstep.StepClock
        The step grid.
    t0 : float
        The trial start (protocol time 0), s of simulation time. Until then, and after the
        protocol or an abort, the command holds where it is.
    frames : joint_frames.JointFrames, optional
        The joint's anatomical frames, which a ``coordinates: jcs`` protocol needs: its DOFs
        are then the JCS's (joint_frames.JcsCoordinates), its POSITION targets absolute JCS
        values, reached from home in the protocol's move.
    ilc : ILCParams, optional
        Learn the protocol's cycles (CycleLearning); None: no learning.

    Attributes
    ----------
    rig, lp, clock, t0
        As given.
    ctl : JointLoadController
        The controller.
    coords : joint_frames.CorCoordinates or joint_frames.JcsCoordinates
        The protocol's coordinates.
    targets : SetpointStream
        The targets, per step.
    q, u : (6,) ndarray
        The commanded offset, m and rad, and its rate, m/s and rad/s.
    target : (6,) ndarray
        The last target given to the controller.
    abort_time : float or None
        Protocol time of an abort, s.
    learning : CycleLearning or None
        The learning, with ``ilc``.
    """

    def __init__(self, rig, lp: LoadProtocol, params: JointLoadParams, clock, t0: float,
                 frames=None, ilc=None):
        self.rig, self.lp, self.clock, self.t0 = rig, lp, clock, t0
        self.ctl = JointLoadController(lp.modes, params)
        self.coords = coordinates_for(rig, lp, frames)
        self._home, targets = position_targets(lp, self.coords)
        self.targets = SetpointStream(rig, targets, clock, t0)
        self.q, self.u, self.target = np.zeros(6), np.zeros(6), np.zeros(6)
        self.abort_time: float | None = None  # protocol time of an abort, s
        self.learning = None if ilc is None else CycleLearning(lp, params, ilc)

    def update(self, k: int, wrench_cor, T_base_cor) -> tuple[np.ndarray, np.ndarray]:
        """State k's wrench and COR pose -> the platform setpoint pose and twist.

        Parameters
        ----------
        k : int
            The state's step.
        wrench_cor : (6,) array_like
            The specimen's wrench on the platform (estimator, at the COR), COR axes, N and
            N*m.
        T_base_cor : (4, 4) ndarray
            The COR pose in base, m.

        Returns
        -------
        T_base_platform : (4, 4) ndarray
            The platform setpoint pose in base, m.
        twist : (6,) ndarray
            Its twist [v of the platform origin; w], base axes, m/s and rad/s.
        """
        tp = self.clock.time(k) - self.t0
        ctl = self.ctl
        if 0.0 <= tp <= self.lp.duration and ctl.abort_reason == '':
            if not ctl.active:
                ctl.start(self.q)
            target, rate = self.targets.offset_and_rate(k)
            target = target - self._home
            load, offset = self.coords.measure(wrench_cor, T_base_cor)
            if self.learning is not None:  # the target, learned over the cycles
                target, rate = self.learning.update(tp, target, rate, load, offset, ctl)
            self.target = target
            self.q, self.u = ctl.update(target, rate, load, offset)
            if not ctl.active:
                self.abort_time = tp
        elif ctl.active and tp > self.lp.duration:
            ctl.active = False  # the protocol is over: hold
        if not ctl.active:
            self.u = np.zeros(6)
        return self.coords.setpoint(self.q, self.u)

    def hold_setpoint(self) -> tuple[np.ndarray, np.ndarray]:
        """The platform setpoint that holds the last command (no rate).

        Returns
        -------
        T_base_platform : (4, 4) ndarray
            The platform setpoint pose in base, m.
        twist : (6,) ndarray
            Its twist (zero rates), m/s and rad/s.
        """
        return self.coords.setpoint(self.q, np.zeros(6))

    def abort(self, k: int, reason: str, code: int = FAULT_LIMIT) -> None:
        """Abort at step k (see JointLoadController.abort).

        Parameters
        ----------
        k : int
            The step.
        reason : str
            Why.
        code : int, optional
            A hexabio_core.hardware FAULT_* (default FAULT_LIMIT).
        """
        if self.ctl.active:
            self.ctl.abort(reason, code)
            self.abort_time = self.clock.time(k) - self.t0
            self.u = np.zeros(6)
