"""A loaded protocol's timeline: its setpoints at 1 kHz, batch samples and trial events.

``Protocol`` compiles a validated ProtocolSpec (hexabio_control.protocol.spec) into tables of
segments (the move, each phase's pauses and motion, the final hold; see the package
docstring for the timeline) that ``Protocol.setpoint`` (one time, the 1 kHz path) and
``Protocol.sample`` (an array of times) evaluate. ``SetpointStream`` is the platform setpoint
of each step of a trial, as the trial runner node and the offline runner both stream it;
``trial_events`` the events they publish and record.
"""
from __future__ import annotations

from bisect import bisect_right
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from hexabio_control.protocol.cor import CorSetpoint
from hexabio_control.protocol.spec import ProtocolSpec
from hexabio_control.protocol.waveforms import compile_term, quintic, term_value, term_values

# hexabio_msgs/msg/TrialEvent constants (no rclpy here: the values are mirrored and tested).
EVENT_TRIAL_START = 0
EVENT_PHASE_START = 1
EVENT_CYCLE_START = 2
EVENT_PHASE_END = 3
EVENT_TRIAL_END = 4
EVENT_ABORT = 5
EVENT_INFO = 6


class PhaseTiming(NamedTuple):
    """Times of a phase, s from the trial start; period is P of the package docstring.

    Attributes
    ----------
    name : str
        The phase's name.
    start : float
        Start of the phase (of its pause_before), s.
    motion_start, motion_end : float
        Start and end of its motion, s.
    end : float
        End of the phase (of its pause_after), s.
    period : float
        P, s: the longest period among its axes.
    preconditioning_cycles : int
        Its cycles before the analysed ones.
    cycles : int
        Its analysed cycles.
    """

    name: str
    start: float
    motion_start: float
    motion_end: float
    end: float
    period: float
    preconditioning_cycles: int
    cycles: int


class Samples(NamedTuple):
    """A protocol evaluated at N trial times (Protocol.sample).

    Attributes
    ----------
    offset : (N, 6) ndarray
        COR offset, m and rad.
    velocity : (N, 6) ndarray
        Its rate, m/s and rad/s.
    phase_index : (N,) ndarray of int
        The phase, -1 during the move and after the end.
    cycle_index : (N,) ndarray of int
        The cycle, 0-based within the phase, -1 outside cycles.
    analysed : (N,) ndarray of bool
        In an analysed cycle.
    """

    offset: np.ndarray  # (N, 6) m, rad
    velocity: np.ndarray  # (N, 6) m/s, rad/s
    phase_index: np.ndarray  # (N,) int, -1 during the move and after the end
    cycle_index: np.ndarray  # (N,) int, 0-based within the phase, -1 outside cycles
    analysed: np.ndarray  # (N,) bool


class Event(NamedTuple):
    """A trial, phase or cycle event (Protocol.events).

    Attributes
    ----------
    t : float
        Time, s from the trial start.
    event : int
        One of EVENT_* (the ids of hexabio_msgs/TrialEvent).
    phase : str
        The phase's name, '' for trial events.
    cycle : int
        0-based cycle of the phase (CYCLE_START), else 0.
    message : str
        The event's text.
    """

    t: float  # s from the trial start
    event: int  # one of EVENT_*
    phase: str  # '' for trial events
    cycle: int  # 0-based cycle of the phase (CYCLE_START), else 0
    message: str


# Compiled tables. Segment: (kind, phase_index, payload); kinds:
_HOLD, _MOVE, _MOTION = 0, 1, 2


class Protocol:
    """A loaded, validated protocol: timeline, setpoints and events (the package docstring).

    Parameters
    ----------
    spec : ProtocolSpec
        The validated document.
    initial_offset : (6,) array_like, optional
        Where the move starts, m and rad (default: home, zeros).
    source : str, optional
        Where the document came from (a file's path).

    Attributes
    ----------
    name, description : str
        The spec's.
    spec : ProtocolSpec
        The validated ProtocolSpec.
    source : str
        As given.
    start_pose : (6,) ndarray
        COR offset the phases start from, m and rad (read-only).
    initial_offset : (6,) ndarray
        COR offset the move starts from, m and rad (read-only).
    move_time : float
        Duration of the move, s.
    phases : tuple of PhaseTiming
        The phases' times.
    duration : float
        The trial's duration, s (from then on the command holds start_pose).

    Raises
    ------
    ValueError
        ``initial_offset`` is not 6 finite values.
    """

    def __init__(self, spec: ProtocolSpec, initial_offset: npt.ArrayLike | None = None,
                 source: str = '<dict>'):
        self.spec = spec
        self.source = source
        self.name = spec.name
        self.description = spec.description
        self.move_time = spec.move_time
        self.start_pose = _readonly(spec.start_pose)
        q0 = np.zeros(6) if initial_offset is None else np.asarray(initial_offset, float)
        if q0.shape != (6,) or not np.all(np.isfinite(q0)):
            raise ValueError(f'initial_offset must be 6 finite values, got {initial_offset!r}')
        self.initial_offset = _readonly(q0)
        self._compile()

    def with_initial_offset(self, offset: npt.ArrayLike) -> 'Protocol':
        """A copy whose move starts at ``offset``, e.g. the rig's current pose.

        Parameters
        ----------
        offset : (6,) array_like
            COR offset, m and rad.

        Returns
        -------
        Protocol
            The same spec and source, its move from ``offset``.

        Raises
        ------
        ValueError
            ``offset`` is not 6 finite values.
        """
        return Protocol(self.spec, offset, self.source)

    def _compile(self) -> None:
        start = tuple(self.start_pose)
        starts, segs, phases = [0.0], [], []
        t = 0.0
        if self.move_time > 0.0:
            dq = _readonly(self.start_pose - self.initial_offset)
            segs.append((_MOVE, -1, (self.initial_offset, dq, self.move_time)))
            t = self.move_time
            starts.append(t)
        for k, ph in enumerate(self.spec.phases):
            n_pre = (ph.preconditioning_cycles if ph.preconditioning_cycles is not None
                     else self.spec.preconditioning_cycles)
            items = ph.axes.items()
            period = max(wf.period for _, _, wf in items)
            motion = (n_pre + ph.cycles) * period
            t_start, t_motion = t, t + ph.pause_before
            terms = tuple(compile_term(i, wf) for i, _, wf in items)
            for kind, length, payload in ((_HOLD, ph.pause_before, start),
                                          (_MOTION, motion, (t_motion, period, n_pre, terms)),
                                          (_HOLD, ph.pause_after, start)):
                if length > 0.0:
                    segs.append((kind, k, payload))
                    t += length
                    starts.append(t)
            phases.append(PhaseTiming(ph.name, t_start, t_motion, t_motion + motion, t,
                                      period, n_pre, ph.cycles))
        segs.append((_HOLD, -1, start))  # from the trial end on
        self._starts, self._segs = starts, segs
        self._initial = tuple(self.initial_offset)
        self.phases = tuple(phases)
        self.duration = t

    # -- the 1 kHz path ----------------------------------------------------------------------
    def setpoint(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Offset and its rate at trial time t.

        Parameters
        ----------
        t : float
            Trial time, s.

        Returns
        -------
        offset : (6,) ndarray
            COR offset, m and rad.
        rate : (6,) ndarray
            Its rate, m/s and rad/s.

        Raises
        ------
        ValueError
            ``t`` is NaN.
        """
        if t != t:
            raise ValueError('setpoint time is NaN')
        k = bisect_right(self._starts, t) - 1
        if k < 0:
            return np.array(self._initial), np.zeros(6)
        kind, _, payload = self._segs[k]
        if kind == _HOLD:
            return np.array(payload), np.zeros(6)
        if kind == _MOVE:
            q0, dq, T = payload
            s, ds = quintic((t - self._starts[k]) / T)
            return q0 + dq * s, dq * (ds / T)
        t_motion, _, _, terms = payload
        q, v = np.array(self.start_pose), np.zeros(6)
        tm = t - t_motion
        for term in terms:
            value, rate = term_value(term, tm)
            q[term[1]] += value
            v[term[1]] = rate
        return q, v

    # -- batch evaluation --------------------------------------------------------------------
    def sample(self, t: npt.ArrayLike) -> Samples:
        """Evaluate the protocol at trial times t; see Samples for the fields.

        Parameters
        ----------
        t : (N,) array_like
            Trial times, s.

        Returns
        -------
        Samples
            The offsets, rates, phases and cycles at t.
        """
        t = np.asarray(t, dtype=float).reshape(-1)
        n = t.size
        q = np.broadcast_to(self.initial_offset, (n, 6)).copy()
        v = np.zeros((n, 6))
        phase = np.full(n, -1, dtype=int)
        cycle = np.full(n, -1, dtype=int)
        analysed = np.zeros(n, dtype=bool)
        k = np.searchsorted(self._starts, t, side='right') - 1
        for s, (kind, p, payload) in enumerate(self._segs):
            m = k == s
            if not m.any():
                continue
            phase[m] = p
            if kind == _HOLD:
                q[m] = payload
            elif kind == _MOVE:
                q0, dq, T = payload
                sv, ds = quintic((t[m] - self._starts[s]) / T)
                q[m] = q0 + sv[:, None] * dq
                v[m] = dq * (ds / T)[:, None]
            else:
                t_motion, period, n_pre, terms = payload
                tm = t[m] - t_motion
                qm = np.broadcast_to(self.start_pose, (tm.size, 6)).copy()
                vm = np.zeros((tm.size, 6))
                for term in terms:
                    value, rate = term_values(term, tm)
                    qm[:, term[1]] += value
                    vm[:, term[1]] = rate
                q[m], v[m] = qm, vm
                c = np.floor(tm / period).astype(int)
                c = np.minimum(c, n_pre + self.phases[p].cycles - 1)
                cycle[m] = c
                analysed[m] = c >= n_pre
        return Samples(q, v, phase, cycle, analysed)

    def analysed_intervals(self) -> list[tuple[float, float]]:
        """[t0, t1) intervals of analysed cycles, s from the trial start, one per phase.

        Returns
        -------
        list of (float, float)
            (t0, t1) per phase, s.
        """
        return [(p.motion_start + p.preconditioning_cycles * p.period, p.motion_end)
                for p in self.phases]

    def events(self) -> list[Event]:
        """Trial, phase and cycle events in time order (ids of hexabio_msgs/TrialEvent).

        Returns
        -------
        list of Event
            TRIAL_START, each phase's PHASE_START, CYCLE_START per cycle and PHASE_END, then
            TRIAL_END.
        """
        out = [Event(0.0, EVENT_TRIAL_START, '', 0, self.name)]
        for p in self.phases:
            out.append(Event(p.start, EVENT_PHASE_START, p.name, 0, ''))
            for c in range(p.preconditioning_cycles + p.cycles):
                what = 'preconditioning' if c < p.preconditioning_cycles else 'analysed'
                out.append(Event(p.motion_start + c * p.period, EVENT_CYCLE_START, p.name, c,
                                 what))
            out.append(Event(p.end, EVENT_PHASE_END, p.name, 0, ''))
        out.append(Event(self.duration, EVENT_TRIAL_END, '', 0, self.name))
        return out

    def summary(self) -> dict:
        """JSON-ready description: name, duration, start pose and phase timings (SI).

        Returns
        -------
        dict
            name, source, duration (s), move_time (s), start_pose (m, rad) and phases (each
            PhaseTiming's fields, s).
        """
        return {'name': self.name, 'source': self.source, 'duration': self.duration,
                'move_time': self.move_time, 'start_pose': self.start_pose.tolist(),
                'phases': [p._asdict() for p in self.phases]}

    def __repr__(self) -> str:
        return (f'Protocol({self.name!r}, duration={self.duration:g} s, '
                f'phases={[p.name for p in self.phases]})')


def _readonly(a: npt.ArrayLike) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


class SetpointStream:
    """The platform setpoint of each step of a trial.

    The protocol at step k's time less ``settle`` (s of home hold first), evaluated in
    blocks of BLOCK steps aligned on multiples of BLOCK. The trial runner node and the
    offline runner both read it, so they compute each setpoint with the same arithmetic (a
    vectorised evaluation of a different set of times may round differently in the last
    bit). ``cor_setpoint`` is the rig's CorSetpoint, built once here.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig whose platform is commanded.
    protocol : Protocol
        The trial's protocol.
    clock : hexabio_core.lockstep.StepClock
        The step grid (its ``times``: the steps' times, s).
    settle : float
        The home hold before protocol time 0, s.

    Attributes
    ----------
    BLOCK : int
        Steps per evaluated block (4096).
    rig, protocol, clock, settle
        As given.
    cor_setpoint : CorSetpoint
        The rig's CorSetpoint, built once here.
    """

    BLOCK = 4096

    def __init__(self, rig: Any, protocol: Protocol, clock, settle: float):
        self.rig, self.protocol, self.clock, self.settle = rig, protocol, clock, settle
        self.cor_setpoint = CorSetpoint(rig)
        self._block = -1
        self._samples = None

    def offset_and_rate(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """COR offset and its rate at step k.

        Parameters
        ----------
        k : int
            The step.

        Returns
        -------
        offset : (6,) ndarray
            COR offset, m and rad.
        rate : (6,) ndarray
            Its rate, m/s and rad/s.
        """
        b, j = divmod(k, self.BLOCK)
        if b != self._block:
            self._samples = self.protocol.sample(
                self.clock.times(b * self.BLOCK, self.BLOCK) - self.settle)
            self._block = b
        return self._samples.offset[j], self._samples.velocity[j]

    def at(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Platform pose and twist in base at step k.

        Parameters
        ----------
        k : int
            The step.

        Returns
        -------
        T_base_platform : (4, 4) ndarray
            Platform pose in base, m.
        twist : (6,) ndarray
            Platform twist [v; w] in base axes (v of the platform origin), m/s and rad/s.
        """
        return self.cor_setpoint(*self.offset_and_rate(k))


def trial_events(protocol: Protocol, settle: float,
                 abort: tuple[float, str] | None = None) -> list[tuple[int, int, str, int, str]]:
    """The trial's events as (stamp_ns, event, phase, cycle, message).

    The trial runner publishes these and the offline runner records them.

    Parameters
    ----------
    protocol : Protocol
        The trial's protocol.
    settle : float
        The settling hold before protocol time 0, s.
    abort : (float, str), optional
        (protocol time s, reason) of an abort: the events after it are dropped and
        EVENT_ABORT ends the list.

    Returns
    -------
    list of (int, int, str, int, str)
        (stamp_ns, event, phase, cycle, message), stamps in ns from the start of the
        settling hold (protocol time 0 is ``settle`` s in).
    """
    events = list(protocol.events())
    if not any(ev[1] == EVENT_TRIAL_START for ev in events):
        events.insert(0, (0.0, EVENT_TRIAL_START, '', 0, ''))
    if not any(ev[1] == EVENT_TRIAL_END for ev in events):
        events.append((protocol.duration, EVENT_TRIAL_END, '', 0, ''))
    if abort is not None:
        events = [ev for ev in events if ev[0] <= abort[0]]
        events.append((abort[0], EVENT_ABORT, '', 0, abort[1]))
    return [(int(round((t + settle) * 1e9)), int(event), str(phase), max(int(cycle), 0),
             str(message)) for t, event, phase, cycle, message in events]
