"""Sensor models of the simulated rig: encoders, the drives' force estimate, the load cell.

All inputs and outputs are SI. The load cell is a 6-axis cell sampled at its own rate: the
true wrench, plus white noise, through a Butterworth low-pass (designed once with
scipy.signal, applied one sample at a time by a compiled biquad cascade with a carried
state, ~1 us instead of ~20 us for scipy.signal.sosfilt per sample), clipped at full scale.
"""
from __future__ import annotations

import numba as nb
import numpy as np
import numpy.typing as npt
from scipy import signal

from hexabio_kinematics.transforms import force_transform

_NOISE_BLOCK = 4096  # samples of noise drawn per Generator call


@nb.njit(cache=True, nogil=True)
def _quantise_into(x, resolution, out):
    for i in range(x.shape[0]):
        out[i] = resolution * np.floor(x[i] / resolution + 0.5) if resolution > 0.0 else x[i]


def quantise(x: npt.ArrayLike, resolution: float) -> np.ndarray:
    """Encoder reading of x (m): the nearest multiple of resolution (m); 0 = ideal.

    Parameters
    ----------
    x : array_like
        Lengths, m.
    resolution : float
        m per count; 0: ideal (x itself).

    Returns
    -------
    ndarray
        The readings, m, of x's shape.
    """
    x = np.ascontiguousarray(x, dtype=float)
    out = np.empty_like(x)
    _quantise_into(x.ravel(), float(resolution), out.ravel())
    return out


@nb.njit(cache=True, nogil=True)
def _encoder_step(x, resolution, last, elapsed, length, velocity):
    """Quantise x into length; velocity and last updated when elapsed > 0.

    velocity = (length - last) / elapsed and last <- length when elapsed > 0, else
    velocity unchanged.
    """
    _quantise_into(x, resolution, length)
    if elapsed > 0.0:
        for i in range(x.shape[0]):
            velocity[i] = (length[i] - last[i]) / elapsed
            last[i] = length[i]


class Encoders:
    """A set of six length encoders of one resolution (m; 0 = ideal) read by an FPGA.

    read(x, elapsed) returns (lengths, velocities), both (6,) new arrays: the lengths
    quantised, the velocities the difference of counts over the elapsed time (s) since the
    previous read (the previous velocities when elapsed is 0).

    Parameters
    ----------
    resolution : float
        m per count; 0 = ideal.
    x0 : (6,) array_like
        The lengths at start, m (the first read's previous lengths).
    state : (2, 6) ndarray or None, optional
        A float array to hold [last lengths; velocities] (a caller packs several encoder
        sets into one array for a single compiled read); None: a new one.

    Attributes
    ----------
    resolution : float
        m per count.
    state : (2, 6) ndarray
        [last lengths, m; velocities, m/s].
    """

    def __init__(self, resolution: float, x0: npt.ArrayLike, state: np.ndarray | None = None):
        self.resolution = float(resolution)
        self.state = np.zeros((2, 6)) if state is None else state
        self._last, self._velocity = self.state
        self._last[:] = quantise(x0, self.resolution)
        self._velocity[:] = 0.0

    def read(self, x: np.ndarray, elapsed: float) -> tuple[np.ndarray, np.ndarray]:
        """Read the six encoders.

        Parameters
        ----------
        x : (6,) ndarray
            The true lengths, m.
        elapsed : float
            Time since the previous read, s.

        Returns
        -------
        lengths : (6,) ndarray
            The lengths quantised, m (a new array).
        velocities : (6,) ndarray
            The difference of counts over ``elapsed``, m/s (a new array; the previous
            velocities when elapsed is 0).
        """
        length = np.empty(6)
        _encoder_step(x, self.resolution, self._last, elapsed, length, self._velocity)
        return length, self._velocity.copy()


@nb.njit(cache=True, nogil=True)
def _scale(x, k):
    return x * k


def drive_force_estimate(torque: np.ndarray, force_per_torque: float) -> np.ndarray:
    """Axial leg force the drive infers from its motor torque: torque 2 pi eta / lead.

    Friction and the nut's inertia are in the estimate's error (as on a real drive).

    Parameters
    ----------
    torque : (6,) ndarray
        Motor torques, N*m.
    force_per_torque : float
        2 pi eta / lead, N/(N*m) (DriveParams.force_per_torque).

    Returns
    -------
    (6,) ndarray
        Axial leg forces, N.
    """
    return _scale(torque, force_per_torque)


@nb.njit(cache=True, nogil=True)
def _sos_step(sos, z, x, y):
    """One sample of a biquad cascade on each channel.

    Direct form II transposed, scipy's sosfilt layout: sos (n, 6), z (n, 2, channels)
    carried state, x, y (channels,).
    """
    for c in range(x.shape[0]):
        v = x[c]
        for s in range(sos.shape[0]):
            out = sos[s, 0] * v + z[s, 0, c]
            z[s, 0, c] = sos[s, 1] * v - sos[s, 4] * out + z[s, 1, c]
            z[s, 1, c] = sos[s, 2] * v - sos[s, 5] * out
            v = out
        y[c] = v


@nb.njit(cache=True, nogil=True)
def _load_cell_step(X, w, noise, sos, z, full_scale, y):
    """Set y <- clip(biquad cascade(X w + noise), +-full_scale), carrying the state z."""
    u = np.empty(6)
    for i in range(6):
        s = noise[i]
        for j in range(6):
            s += X[i, j] * w[j]
        u[i] = s
    _sos_step(sos, z, u, y)
    for i in range(6):
        y[i] = min(full_scale[i], max(-full_scale[i], y[i]))


class LoadCell:
    """A 6-axis load cell reading the specimen's wrench in its own frame.

    sample(w_cor) takes the wrench at the COR (COR axes, N and N*m) and returns one
    filtered, noisy, clipped sample (6,) at the load-cell origin in load-cell axes. The
    noise std of the output is the parameterised one.

    Parameters
    ----------
    params : LoadCellParams
        params.LoadCellParams: rate, low-pass, noise and full scale.
    T_load_cell_cor : (4, 4) array_like
        T_load_cell_specimen_cor: the COR in the load-cell frame (m).
    rng : numpy.random.Generator
        The noise's generator.

    Attributes
    ----------
    params
        As given.
    sos : (n, 6) ndarray
        The Butterworth low-pass as a biquad cascade (scipy.signal's sos layout).
    input_noise_std : (6,) ndarray
        The white noise's std before the filter, N and N*m.
    X_lc_cor : (6, 6) ndarray
        The force transform of a COR wrench to the load cell.
    full_scale : (6,) ndarray
        |reading| is clipped here, N and N*m.
    filter_state : (n, 2, 6) ndarray
        The biquad cascade's carried state.
    """

    def __init__(self, params, T_load_cell_cor: npt.ArrayLike, rng: np.random.Generator):
        self.params = params
        self.sos = np.ascontiguousarray(
            signal.butter(params.filter_order, params.bandwidth, fs=params.sample_rate,
                          output='sos'))
        impulse = np.zeros(int(50 * params.sample_rate / params.bandwidth) + 64)
        impulse[0] = 1.0
        noise_gain = np.sqrt(np.sum(signal.sosfilt(self.sos, impulse) ** 2))
        out_std = np.array([params.force_noise_std] * 3 + [params.torque_noise_std] * 3)
        self.input_noise_std = out_std / noise_gain
        self.X_lc_cor = force_transform(T_load_cell_cor)
        self.full_scale = np.array(params.full_scale, dtype=float)
        self._zi_unit = signal.sosfilt_zi(self.sos)  # (n, 2): steady state for a unit input
        self.filter_state = np.zeros((self.sos.shape[0], 2, 6))
        self._rng = rng
        self._noise = np.empty((0, 6))
        self._k = 0

    def reset(self, w_cor: npt.ArrayLike) -> np.ndarray:
        """Start the filter in steady state at w_cor (COR frame); returns that reading.

        Parameters
        ----------
        w_cor : (6,) array_like
            The wrench at the COR, COR axes, N and N*m.

        Returns
        -------
        (6,) ndarray
            The reading, load-cell origin and axes, N and N*m, clipped at full scale (no
            noise).
        """
        w = self.X_lc_cor @ np.asarray(w_cor, dtype=float)
        self.filter_state[:] = self._zi_unit[:, :, None] * w[None, None, :]
        return np.clip(w, -self.full_scale, self.full_scale)

    def sample(self, w_cor: np.ndarray) -> np.ndarray:
        """One sample (6,) (a new array) for the true wrench w_cor (6,) at the COR.

        Parameters
        ----------
        w_cor : (6,) ndarray
            The true wrench at the COR, COR axes, N and N*m.

        Returns
        -------
        (6,) ndarray
            The filtered, noisy, clipped reading, load-cell origin and axes, N and N*m.
        """
        if self._k == self._noise.shape[0]:
            self._draw_noise()
        y = np.empty(6)
        _load_cell_step(self.X_lc_cor, w_cor, self._noise[self._k], self.sos, self.filter_state,
                        self.full_scale, y)
        self._k += 1
        return y

    def _draw_noise(self) -> None:
        self._noise = self._rng.standard_normal((_NOISE_BLOCK, 6)) * self.input_noise_std
        self._k = 0

    def reserve(self, n: int) -> tuple[np.ndarray, int] | None:
        """Take the noise of the next n samples, for a compiled caller.

        For a caller that runs _load_cell_step itself (SimRig.read); None when they straddle
        two blocks (then call sample n times). Either way the random stream is the one
        sample() draws.

        Parameters
        ----------
        n : int
            Number of samples.

        Returns
        -------
        tuple of (ndarray, int) or None
            (noise block, first row) of the next n samples, taken; None when they straddle
            two blocks.
        """
        if self._k == self._noise.shape[0]:
            self._draw_noise()
        k = self._k
        if k + n > self._noise.shape[0]:
            return None
        self._k = k + n
        return self._noise, k


# rows of read_sensors' output block (6, 6)
RS_LACT, RS_VACT, RS_FACT, RS_LSEN, RS_VSEN, RS_WLC = range(6)
# read_sensors' constants (packed: few arguments keep numba's per-call dispatch short)
_RC_RES_ACT, _RC_RES_SEN, _RC_GAMMA = 0, 1, 2  # encoder resolutions, m; force per torque
_RC_X_NUT, _RC_X_SEN, _RC_X_TORQUE, _RC_X_WCOR = 3, 4, 5, 6  # offsets in the physics state
_RC_XLC = 7      # (36) the load cell's force transform COR -> load cell, row-major
_RC_FS = 43      # (6) its full scale
_RC_SOS = 49     # (n, 6) its biquad cascade


def read_sensors_consts(resolution_actuator: float, resolution_sensing: float,
                        force_per_torque: float, offsets: tuple[int, int, int, int],
                        load_cell: LoadCell) -> np.ndarray:
    """The constants of read_sensors, packed into one float array.

    Encoder resolutions (m), the drives' force per torque, the offsets in the physics state
    of the nut lengths, sensing lengths, motor torques and COR wrench, and the load cell's
    transform, full scale and filter.

    Parameters
    ----------
    resolution_actuator, resolution_sensing : float
        The actuator and sensing encoders' resolutions, m.
    force_per_torque : float
        The drives' force per torque, N/(N*m).
    offsets : tuple of int
        Offsets in the physics state of the nut lengths, sensing lengths, motor torques and
        COR wrench.
    load_cell : LoadCell
        The load cell (its transform, full scale and filter).

    Returns
    -------
    ndarray
        The constants (the _RC_* offsets).
    """
    return np.concatenate([[resolution_actuator, resolution_sensing, force_per_torque],
                           offsets, load_cell.X_lc_cor.ravel(), load_cell.full_scale,
                           load_cell.sos.ravel()]).astype(float)


@nb.njit(cache=True, nogil=True)
def read_sensors(x, elapsed, enc, consts, noise, k, n_lc, z, w_lc, out):
    """All the simulated rig's sensors of one read into out (6, 6) (rows RS_*), compiled.

    The actuator and sensing encoders (Encoders.read on the state enc (2, 2, 6)), the
    drives' force estimate (drive_force_estimate) and n_lc load-cell samples of the true
    wrench with noise rows k .. k + n_lc - 1 (LoadCell.sample; its last reading w_lc (6,) is
    updated, z is its filter state). x is the physics state, consts read_sensors_consts()
    (the offsets are passed, not imported: numba's cache would not see physics.py change).

    Parameters
    ----------
    x : ndarray
        The physics state.
    elapsed : float
        Time since the previous read, s.
    enc : (2, 2, 6) ndarray
        The actuator and sensing encoders' states (Encoders.state each), updated.
    consts : ndarray
        read_sensors_consts().
    noise : (m, 6) ndarray
        The load cell's noise block (LoadCell.reserve).
    k : int
        Its first row.
    n_lc : int
        Number of load-cell samples.
    z : (n, 2, 6) ndarray
        The load cell's filter state, updated.
    w_lc : (6,) ndarray
        The load cell's last reading, N and N*m, updated.
    out : (6, 6) ndarray
        Output rows RS_*: actuator lengths, m, and velocities, m/s; drive forces, N;
        sensing lengths, m, and velocities, m/s; the load-cell reading, N and N*m.
    """
    i_nut, i_sen = int(consts[_RC_X_NUT]), int(consts[_RC_X_SEN])
    i_torque, i_wcor = int(consts[_RC_X_TORQUE]), int(consts[_RC_X_WCOR])
    _encoder_step(x[i_nut:i_nut + 6], consts[_RC_RES_ACT], enc[0, 0], elapsed, out[RS_LACT],
                  enc[0, 1])
    _encoder_step(x[i_sen:i_sen + 6], consts[_RC_RES_SEN], enc[1, 0], elapsed, out[RS_LSEN],
                  enc[1, 1])
    w_cor = x[i_wcor:i_wcor + 6]
    X = consts[_RC_XLC:_RC_XLC + 36].reshape((6, 6))
    full_scale = consts[_RC_FS:_RC_FS + 6]
    sos = consts[_RC_SOS:].reshape((-1, 6))
    for s in range(n_lc):
        _load_cell_step(X, w_cor, noise[k + s], sos, z, full_scale, w_lc)
    for i in range(6):
        out[RS_VACT, i] = enc[0, 1, i]
        out[RS_VSEN, i] = enc[1, 1, i]
        out[RS_FACT, i] = x[i_torque + i] * consts[_RC_GAMMA]
        out[RS_WLC, i] = w_lc[i]
