"""State and disturbance estimation for the MPC, on the same discrete models as the prediction.

* :class:`DisturbanceObserver` (oracle setting): the reduced state and the force are measured
  exactly, so the only unknown is the model error, estimated as an additive state disturbance
  ``w`` (4,) and a force output offset ``d_F``.
* :class:`ModeAwareKalmanFilter` (sensors setting): measurements ``y = [F_n, theta_m,
  omega_m]`` (force only in contact). The filter runs on the model of the estimated mode
  (contact when the measured force is positive, else home or open; in contact ``slip+``,
  ``slip-`` or ``stick`` by :func:`mpc.model.contact_mode`, the automaton's switch laws on the
  estimate) and, in contact, estimates two disturbances: an input current offset ``d_u`` [A]
  and a force-sensor/output offset ``d_F`` [N] (two disturbances for the two outputs that are
  constant at a steady state, F_n and theta_m).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from wedge_env.modes import HOME, IN_CONTACT, OM_M, OPEN, SLIP_POS, TH_M, TH_WB

from .model import ENGAGED, MODES, NX, REDUCED, PredictionModels, contact_mode

_I_THM = REDUCED.index(TH_M)
_I_OMM = REDUCED.index(OM_M)
_I_THWB = REDUCED.index(TH_WB)


def contact_shift(models: PredictionModels, theta_wb: float, force: float) -> float:
    """Wedge-angle shift [rad] that puts the model's contact angle where the plate was met.

    ``theta_wb`` [rad] is the wedge angle at the first sample in contact and ``force`` [N] the
    force measured there; the plate was met at about ``theta_wb - force / (k_wp R tan)``.
    Adding ``shift * [n, 0, 1, 0]`` to the plant's reduced state (the shaft twist is kept)
    gives the model's coordinates.
    """
    p = models.params
    met = theta_wb - max(force, 0.0) / p.force_per_wedge_rad
    return float(p.theta_contact - met)


class DisturbanceObserver:
    """Model-error estimates from exact state and force measurements (oracle setting).

    An additive state disturbance ``w`` (4,) of the prediction ``xr+ = A xr + B I + c + w`` and
    a force output offset ``d_F`` [N] (measured ``F_n`` minus the model's ``C xr + f0``): both
    are low-pass filters of the residuals, ``w <- w + gain (x_now - (A x_prev + B I_prev + c +
    w))``, updated only over steps that start and end in the same slip, with that slip's model;
    each slip sign has its own estimates (a wrong ``mu_c`` errs the other way in the other
    sign), read with :meth:`estimate`. With one disturbance per measured quantity, the
    equilibrium target makes the force tracking offset-free at any stable closed-loop steady
    state (Pannocchia & Rawlings 2003); ``d_F`` is needed because the model's force row
    contains the plate's inertial term, which a wrong ``mu_c`` biases. ``w``, ``d_F``: the
    estimates of the last slip updated.
    """

    def __init__(self, models: PredictionModels, gain: float, steps: int = 1) -> None:
        if not 0.0 <= gain <= 1.0:
            raise ValueError(f"disturbance gain must lie in [0, 1], got {gain!r}")
        if not (isinstance(steps, int) and steps >= 1):
            raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
        self.models, self.gain = models, float(gain)
        #: model steps between two measurements (a decision of ``steps`` plant steps, the
        #: current held): the residual is over the ``steps``-step prediction, the gain that
        #: of ``steps`` single steps, ``1 - (1 - gain)^steps``, on the mean per-step residual
        self.steps = steps
        self._gain_d = 1.0 - (1.0 - self.gain) ** steps
        self.reset()

    def reset(self) -> None:
        self._w = {m: np.zeros(NX) for m in ENGAGED}
        self._d_F = dict.fromkeys(ENGAGED, 0.0)
        self.w, self.d_F = self._w[SLIP_POS], 0.0
        self._prev: tuple[np.ndarray, int, float] | None = None

    def estimate(self, mode: int) -> tuple[np.ndarray, float]:
        """``(w, d_F)`` of the slip ``mode`` (``SLIP_POS`` or ``SLIP_NEG``)."""
        return self._w[mode], self._d_F[mode]

    def update(self, x: np.ndarray, mode: int, force: float) -> tuple[np.ndarray, float]:
        """Take the measured reduced state ``x`` and force ``force`` [N] in ``mode``; returns
        the estimates ``(w, d_F)`` of that mode (of slip+ outside slip)."""
        if self._prev is not None and self.gain > 0.0:
            x_prev, mode_prev, u_prev = self._prev
            if mode in ENGAGED and mode_prev == mode:
                m = self.models.for_mode(mode)
                w = self._w[mode]
                if self.steps == 1:
                    resid = x - (m.A @ x_prev + m.B * u_prev + m.c + w)
                    gain = self.gain
                else:
                    xp = x_prev
                    for _ in range(self.steps):
                        xp = m.A @ xp + m.B * u_prev + m.c + w
                    resid = (x - xp) / self.steps
                    gain = self._gain_d
                self._w[mode] = w = w + gain * resid
                d_F = self._d_F[mode]
                self._d_F[mode] = d_F = d_F + gain * (force - (m.C @ x + m.f0) - d_F)
                self.w, self.d_F = w, d_F
        self._prev = (np.array(x, dtype=float), mode, 0.0)
        return self.estimate(mode if mode in ENGAGED else SLIP_POS)

    def skip(self) -> None:
        """A sample was rejected: the next residual must not span the gap."""
        self._prev = None

    def applied(self, current: float) -> None:
        """Record the current [A] applied from the last measured state on."""
        if self._prev is not None:
            self._prev = (self._prev[0], self._prev[1], float(current))


@functools.cache
def _kf_update(compile: bool):
    """The Kalman filter's measurement update (Joseph form) as one function on bound buffers
    (:class:`~mpc.buffered.BufferedFunction`, shared by every filter of the process: a call
    is synchronous): ``(xi, P, y, H, off, m, R) -> (xi+, P+)`` with the prediction ``H xi +
    off`` of ``y`` and the rows ``m`` (1: measured; an unmeasured row has a zero row, unit
    variance and zero innovation: it changes nothing)."""
    import casadi as ca

    from .buffered import BufferedFunction

    n = NX + 2
    xi, P = ca.SX.sym("xi", n), ca.SX.sym("P", n, n)
    y, H, off = ca.SX.sym("y", 3), ca.SX.sym("H", 3, n), ca.SX.sym("off", 3)
    m, R = ca.SX.sym("m", 3), ca.SX.sym("R", 3)
    Hm = ca.diag(m) @ H
    S = Hm @ P @ Hm.T + ca.diag(m * R + (1 - m))
    K = ca.solve(S, Hm @ P).T
    xn = xi + K @ (m * (y - (H @ xi + off)))
    Ikh = ca.SX.eye(n) - K @ Hm
    Pn = Ikh @ P @ Ikh.T + K @ ca.diag(m * R) @ K.T
    f = ca.Function("kf_update", [xi, P, y, H, off, m, R], [xn, Pn], {"cse": True})
    return BufferedFunction(f, compile=compile)


def measurement_rows(models: PredictionModels, mode: int) -> tuple[np.ndarray, np.ndarray]:
    """``(H (3, 6), off (3,))``: the Kalman filter's prediction ``H xi + off`` of ``y = [F_n,
    theta_m, omega_m]`` in ``mode`` (the force row zero outside contact)."""
    m = models.for_mode(mode)
    H = np.zeros((3, NX + 2))
    off = np.zeros(3)
    if IN_CONTACT[mode]:
        H[0, :NX], H[0, NX + 1] = m.C, 1.0
        off[0] = m.f0
    H[1, _I_THM] = 1.0
    H[2, _I_OMM] = 1.0
    return H, off


def kf_matrices(models: PredictionModels) -> tuple:
    """``(models, {mode: (F, Bu, cc, H, off)})``: the Kalman filter's prediction and
    measurement matrices of every mode, prepared once per model set (``per_mode`` of
    :class:`ModeAwareKalmanFilter`: a model switch builds no matrices)."""
    kf = ModeAwareKalmanFilter.__new__(ModeAwareKalmanFilter)
    kf.models = models
    return models, {mode: kf._matrices(mode) for mode in MODES}


def kf_update_function():
    """The Kalman filter's measurement update as a ``casadi.Function`` (:func:`_kf_update`)."""
    return _kf_update(False).f


#: rows measured in contact (force, motor angle, speed) and out of it (no force)
_ROWS_CONTACT = np.ones(3)
_ROWS_OPEN = np.array([0.0, 1.0, 1.0])


#: the online force-noise estimate replaces the spec's std only beyond this factor of it (the
#: samples just before a contact carry some force: the RMS of a 20 N sensor reads 21-22 N)
NOISE_MARGIN = 1.25


class ModeAwareKalmanFilter:
    """Kalman filter on the augmented state ``[xr (4), d_u, d_F]`` with the mode's model.

    Args:
        models: prediction models (the control-step models are used).
        q_std: process noise std per step of ``[theta_m, omega_m, theta_wb, omega_wb, d_u, d_F]``.
        r_std: measurement noise std of ``[F_n [N], theta_m [rad], omega_m [rad/s]]``.
        force_on: measured force [N] above which the plate counts as in contact (default
            ``1 N + 4 r_std[0]``; the first contact needs ``1 N + 5 r_std[0]``). Once in
            contact, a closed clearance in the estimate also counts as contact, so sensor noise
            does not flip the mode at low forces.
        adapt_contact: at the first contact, shift the model's coordinates so that its contact
            angle is where the plate was actually met (see :func:`contact_shift`); makes the
            filter and the MPC tolerate an unknown wedge geometry.
        speed_band: hysteresis [rad/s] of the relative wedge speed in the contact-mode choice
            (:func:`mpc.model.contact_mode`).
        contact_samples: the first contact needs this many successive force samples above
            its threshold (persistent evidence: one noisy sample does not anchor the model).
        noise_samples: the force-noise std is also estimated online (the RMS of the samples
            before the first contact: the plate is not touched, the force reads noise only),
            from this many on; the thresholds and the force row's noise use the larger of the
            estimate and the spec's ``r_std[0]`` (the estimate only beyond
            :data:`NOISE_MARGIN` times the spec).
        revise_samples: a first contact is revised (un-anchored) when the mean force of this
            many samples after it stays within one standard error of zero (no plate there).
        per_mode: ``(models, matrices)`` of :func:`kf_matrices` prepared ahead (used if built
            from these ``models``; else built here).

    The filter works in the model's coordinates: ``x`` is the plant's reduced state plus
    ``shift * [n, 0, 1, 0]`` (``shift`` [rad] of wedge angle, 0 until anchored).
    """

    def __init__(
        self,
        models: PredictionModels,
        q_std: np.ndarray,
        r_std: np.ndarray,
        force_on: float | None = None,
        estimate_disturbance: bool = True,
        adapt_contact: bool = True,
        speed_band: float = 5e-3,
        contact_samples: int = 2,
        noise_samples: int = 10,
        revise_samples: int = 30,
        compile: bool = True,
        per_mode: tuple | None = None,
    ) -> None:
        self.models = models
        self.contact_samples = max(int(contact_samples), 1)
        self.noise_samples = max(int(noise_samples), 2)
        self.revise_samples = max(int(revise_samples), 0)
        self.force_std = float(r_std[0])  # the sensor spec's force-noise std [N]
        self._explicit_on = force_on is not None
        self.Qn = np.diag(np.asarray(q_std, dtype=float) ** 2)
        self.Rn = np.diag(np.asarray(r_std, dtype=float) ** 2)
        self._Q_frozen = self.Qn.copy()
        self._Q_frozen[NX:, NX:] = 0.0
        if self.Qn.shape != (NX + 2, NX + 2) or self.Rn.shape != (3, 3):
            raise ValueError("q_std needs 6 entries and r_std 3 entries")
        self.force_on = 1.0 + 4.0 * float(r_std[0]) if force_on is None else float(force_on)
        self.force_first = max(self.force_on, 1.0 + 5.0 * float(r_std[0]))
        self.estimate_disturbance = bool(estimate_disturbance)
        self.adapt_contact = bool(adapt_contact)
        if not speed_band >= 0:
            raise ValueError(f"speed_band must be >= 0 rad/s, got {speed_band!r}")
        self.speed_band = float(speed_band)
        self._theta_c = models.params.theta_contact
        p = models.params
        self._n = float(p.n)
        self._n_ksc, self._release = float(p.n * p.k_sc), float(p.release_torque)
        self._r_diag = self.Rn.diagonal()  # a view: follows _set_noise
        self._y = np.zeros(3)  # the reading in the model's coordinates (prepare)
        self._update = _kf_update(bool(compile))
        if per_mode is not None and per_mode[0] is models:
            self._per_mode = per_mode[1]
        else:
            self._per_mode = {mode: self._matrices(mode) for mode in MODES}
        self.reset()

    def reset(self, x0: np.ndarray | None = None) -> None:
        """Start at rest at home (or at ``x0``), with a small initial uncertainty."""
        self.xi = np.zeros(NX + 2)
        if x0 is not None:
            self.xi[:NX] = x0
        self.P = np.diag([1e-4, 1e-2, 1e-8, 1e-4, 1e-6, 1e2])
        self.mode = HOME
        self._started = False
        self.shift = 0.0
        self._anchored = False
        self._evidence = 0  # successive force samples above the first-contact threshold
        self._pre = [0, 0.0]  # samples and sum of squares of the force before contact
        self._post = [0, 0.0]  # samples and sum of the force since the first contact
        self.revisions = 0  # first contacts revised in this episode
        self.noise_std = self.force_std  # the force-noise std in use [N]
        self._set_noise(self.force_std)

    def _set_noise(self, std: float) -> None:
        """Use the force-noise std ``std`` [N] for the thresholds and the force row."""
        self.noise_std = float(std)
        if not self._explicit_on:
            self.force_on = 1.0 + 4.0 * self.noise_std
        self.force_first = max(self.force_on, 1.0 + 5.0 * self.noise_std)
        self.Rn[0, 0] = self.noise_std**2

    def _observe_noise(self, force_meas: float) -> None:
        """Before the first contact: the running RMS of the force (noise only) raises the
        force-noise std in use when it exceeds the spec's."""
        n, ss = self._pre
        self._pre = [n + 1, ss + force_meas * force_meas]
        if n + 1 >= self.noise_samples:
            rms = math.sqrt(self._pre[1] / self._pre[0])
            self._set_noise(rms if rms > NOISE_MARGIN * self.force_std else self.force_std)

    def _revise(self, force_meas: float) -> None:
        """After the first contact: un-anchor it if the force's mean over ``revise_samples``
        stays within one standard error of zero (the plate was not there)."""
        n, sf = self._post
        if n >= self.revise_samples:
            return
        n, sf = n + 1, sf + force_meas
        self._post = [n, sf]
        if n == self.revise_samples and sf / n < self.noise_std / math.sqrt(n):
            self.xi[_I_THWB] -= self.shift
            self.xi[_I_THM] -= self.models.params.n * self.shift
            self.shift = 0.0
            self._anchored = False
            self._evidence = 0
            self._post = [0, 0.0]
            self.revisions += 1

    # ------------------------------------------------------------------ internals
    def _matrices(self, mode: int) -> tuple:
        """``(F, Bu, cc, H, off)`` of ``mode``: the augmented prediction
        (:meth:`_augmented`) and the measurement rows ``H xi + off`` of ``y`` (the force row
        zero outside contact)."""
        return (*self._augmented(mode), *measurement_rows(self.models, mode))

    def _augmented(self, mode: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        m = self.models.for_mode(mode)
        F = np.eye(NX + 2)
        F[:NX, :NX] = m.A
        if IN_CONTACT[mode]:
            F[:NX, NX] = m.B  # input disturbance acts in contact only
        Bu = np.concatenate([m.B, [0.0, 0.0]])
        cc = np.concatenate([m.c, [0.0, 0.0]])
        return F, Bu, cc

    def _guess_mode(self, force_meas: float) -> int:
        """``HOME``, ``OPEN`` or ``SLIP_POS`` (standing for contact: :meth:`update` then picks
        the contact mode)."""
        x = self.xi  # the prior estimate
        if not self._anchored:  # before the first contact: the force sensor alone, persistently
            self._evidence = self._evidence + 1 if force_meas > self.force_first else 0
            if self._evidence >= self.contact_samples:
                return SLIP_POS
            if self._evidence == 0:
                self._observe_noise(force_meas)
        elif force_meas > self.force_on or float(x[_I_THWB]) >= self._theta_c:
            return SLIP_POS
        th_wb = float(x[_I_THWB])
        # the home mode's release guard (WedgeClutchParams.release_margin)
        net = self._n_ksc * (float(x[_I_THM]) - self._n * th_wb) - self._release
        if th_wb <= self.shift and net <= 0.0:
            return HOME
        return OPEN

    def _anchor(self, force_meas: float) -> None:
        """First contact: fix the coordinate shift (if adapting) and apply it to the state."""
        self._anchored = True
        if not self.adapt_contact:
            return
        self.shift = contact_shift(self.models, self.xi[_I_THWB], force_meas)
        self.xi[_I_THWB] += self.shift
        self.xi[_I_THM] += self.models.params.n * self.shift

    # ------------------------------------------------------------------ public
    def update(self, y: np.ndarray, engaged: int | None = None) -> int:
        """Measurement update with ``y = [F_n, theta_m, omega_m]``; returns the estimated mode
        (``HOME``, ``OPEN``, or in contact ``SLIP_POS``, ``SLIP_NEG``, ``STICK``: ``engaged``
        if given, else :func:`mpc.model.contact_mode` on the prior estimate)."""
        mode, yv = self.prepare(y, engaged)
        self.finish(mode, yv)
        return mode

    def prepare(self, y: np.ndarray, engaged: int | None = None) -> tuple[int, np.ndarray]:
        """:meth:`update` up to the filter's algebra: the mode logic (first sample, contact
        evidence, anchoring, revision, noise estimate) and the reading in the model's
        coordinates; ``(mode, y')``. Then :meth:`finish` (or a fused call and :meth:`take`)."""
        f0, y1, y2 = float(y[0]), float(y[1]), float(y[2])
        n = self._n
        if not self._started:  # first sample: take the motor measurements directly
            self.xi[_I_THM], self.xi[_I_OMM] = y1, y2
            self.xi[_I_THWB] = max(y1 / n, 0.0)
            self._started = True
        y1 += n * self.shift  # into the model's coordinates
        if self._anchored and self.revise_samples:
            self._revise(f0)
        mode = self._guess_mode(f0)
        if mode == SLIP_POS and not self._anchored:
            self._anchor(f0)
            y1 += n * self.shift
        if mode == SLIP_POS:  # in contact: which contact mode
            if engaged is None:
                p = self.models.params
                engaged = contact_mode(
                    p, self.models.modes, self.mode, self.xi[:NX], self.speed_band
                )
            elif not IN_CONTACT[engaged]:
                raise ValueError(f"engaged must be a contact mode, got {engaged!r}")
            mode = engaged
        yv = self._y
        yv[0] = f0 if IN_CONTACT[mode] else 0.0  # not used out of contact
        yv[1] = y1
        yv[2] = y2
        return mode, yv

    def finish(self, mode: int, yv: np.ndarray) -> None:
        """The measurement update of :meth:`prepare`'s ``(mode, y')``."""
        contact = IN_CONTACT[mode]
        _, _, _, H, off = self._per_mode[mode]
        fn = self._update  # shared by every filter: every input is written
        ins = fn.ins
        ins[0][:] = self.xi
        ins[1][...] = self.P
        ins[2][:] = yv
        ins[3][...] = H
        ins[4][:] = off
        ins[5][:] = _ROWS_CONTACT if contact else _ROWS_OPEN
        ins[6][:] = self._r_diag
        fn.run()
        self.take(mode, fn.outs[0], fn.outs[1])

    def take(self, mode: int, xi: np.ndarray, P: np.ndarray) -> None:
        """Store the updated estimate ``(xi, P)`` (copied) of ``mode`` (a fused call's)."""
        self.xi = xi.copy()
        self.P = P.copy()
        if not IN_CONTACT[mode] and self.xi[_I_THWB] < self.shift:
            self.xi[_I_THWB] = self.shift  # the wedge cannot pass its end stop
        self.mode = mode

    @property
    def noise_variances(self) -> np.ndarray:
        """The measurement noise variances of ``[F_n, theta_m, omega_m]`` in use (a view)."""
        return self._r_diag

    def predict(self, current: float) -> None:
        """Time update over one control step with ``current`` [A] in the estimated mode."""
        F, Bu, cc, _, _ = self._per_mode[self.mode]
        self.xi = F @ self.xi + Bu * current + cc
        # disturbances frozen outside contact
        Q = self.Qn if IN_CONTACT[self.mode] and self.estimate_disturbance else self._Q_frozen
        self.P = F @ self.P @ F.T + Q

    @property
    def x(self) -> np.ndarray:
        """Reduced state estimate (4,)."""
        return self.xi[:NX].copy()

    @property
    def d_u(self) -> float:
        """Input (current) disturbance estimate [A]."""
        return float(self.xi[NX])

    @property
    def d_F(self) -> float:
        """Force output offset estimate [N] (measured = model force + d_F)."""
        return float(self.xi[NX + 1])
