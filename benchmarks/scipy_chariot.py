"""Hand-written SciPy model of the Chariot two-speed gearbox: the peer baseline of issue 7.

What a Python engineer would write without gearlib: numpy matrices and
``scipy.integrate.solve_ivp`` (Radau or BDF) with terminal events for the clutch mode switches.
Same parameters as the gearlib model (``gearlib.systems.chariot.parameters``).

Model (paper Eqs. 8-19; coordinates q = [phi_m, phi_cd1, phi_cf1, phi_cd2, phi_cf2, phi_L]):

- ``M qdd + xi_s K qd + K q = F_Tm + F_c + F_TL`` (Eq. 8), M diagonal with the bull gear counted
  once (M11 = 2 (J_m + J_g1) + n12^2 J_g2), ``K = B^T diag(k) B`` where the spring twists are
  ``theta = B q`` = [phi_g2 - phi_cd1, phi_cd2 - phi_cd1, phi_g5 - phi_g4, phi_L - phi_cf2] with
  phi_g2 = -n12 phi_m, phi_g4 = -n34 phi_cf1, phi_g5 = -phi_cf2/n56 (Eqs. 1, 5, 10b).
  Positions enter only through the twists, so the integrator carries theta (4) instead of q: the
  absolute angles grow to ~700 rad and would make a relative tolerance meaningless for twists of
  ~1e-3 rad. ``thetad = B qd``.
- Forces: 2 T_m = 2 k_mt I_m on phi_m; clutch j torque T_cj acts +T_cj on its disk, -T_cj on its
  flange (Eq. 11b); dyno -T_L on phi_L with T_L = T_Lset tanh(V_d Omega_L) (Eq. 13).
- Motors (two, identical, one current state per motor): L_m dI/dt = V_m - R_m I - k_mb Omega_m
  (Eq. 12a); PID V_m = kp e + kI int(e) - kd dOmega_m/dt, e = Omega_set - Omega_m (Eq. 12b with an
  ideal derivative of the measured speed; dOmega_m/dt comes from the mode's mass-matrix solve, V_m
  only enters dI/dt, so there is no algebraic loop), clipped to +-V_m_max.
- Coils (fixed gap h_eff): L_c di_j/dt + R_c i_j = V_j(t), f_nj = k_fn i_j^2 (Eq. 16, h_d = 0).
- Clutch j, slip speed ``w_j = Omega_cfj - Omega_cdj`` (= gearlib Clutch ``w_rel`` with flange_a =
  disk, flange_b = flange; ``T_cj`` = gearlib ``tau``). Modes (gearlib codes): forward (1)
  ``T = cgeo f_n mu(w)``, backward (-1) ``T = -cgeo f_n mu(-w)``, stuck (0) disk and flange merged
  into one DOF, ``T`` from the constrained equations (disk row of Eq. 8), free (2) ``T = 0``;
  ``mu(w) = mu_k + (mu_s - mu_k) exp(-(w/Omega_stb)^delta)`` (Eq. 15). Invariants (held in a mode):
  forward ``w >= 0, f_n >= 0``; backward ``w <= 0, f_n >= 0``; stuck ``|T| <= mu_s f_n cgeo``,
  ``f_n >= 0``; free ``f_n <= 0``. The breakaway capacity follows the present normal force (the
  paper's Eq. 19 compares with T_cmax at full force).
- Mode logic, as gearlib's: a terminal event fires when an invariant g falls below -2 tol; at the
  event a candidate combination is accepted if every invariant has g > tol, or |g| <= tol and
  dg/dt >= -tol (first order, with dg/dt from the candidate mode); candidates are searched
  breadth-first, a failing clutch trying its successors in the order forward/backward -> stuck,
  opposite direction, free; stuck -> forward, backward, free; free -> forward, backward, stuck.
  Paper modes: I none stuck, II clutch 1 stuck, III clutch 2 stuck, IV both (reported as 1-4).
  Event tolerances: tol = 1e-10 times the nominal value (slip 1 rad/s, force f_nmax, torque
  mu_k f_nmax cgeo). Beyond a mode's switching surface (e.g. w < 0 while sliding forward, only
  seen by rejected steps, Newton iterates and the 2e-10 rad/s overshoot before an event) mu is held
  at mu_s instead of continuing exp(+|w|/Omega_stb); without that BDF's predictor blows up when a
  clutch approaches lock.
- Scenarios: start in the steady state of the old gear (Newton solve at Omega_m = Omega_set),
  clutch voltages cross-ramped linearly over [t_shift, t_shift + t_ramp]; the integration is
  restarted at the ramp corners and at every switch.

State of a mode with nv speeds: y = [theta(4), v(nv), I_m, int_e, i_1, i_2].
"""
from __future__ import annotations

import math
import time as _time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from gearlib.systems.chariot.parameters import chariot_parameters
from gearlib.units import convert

BACKWARD, STUCK, FORWARD, FREE = -1, 0, 1, 2
CODE_NAME = {BACKWARD: "backward", STUCK: "stuck", FORWARD: "forward", FREE: "free"}
SUCCESSORS = {FORWARD: (STUCK, BACKWARD, FREE), BACKWARD: (STUCK, FORWARD, FREE),
              STUCK: (FORWARD, BACKWARD, FREE), FREE: (FORWARD, BACKWARD, STUCK)}
DISK, FLANGE = (1, 3), (2, 4)          # DOF index of clutch j's disk / flange
RPM = convert(1.0, "rad/s", "rpm")
LBIN = convert(1.0, "N.m", "lb.in")
EVENT_TOL = 1e-10                       # relative invariant tolerance (gearlib's default)


def paper_mode(combo) -> int:
    """Paper mode I-IV as 1-4: 1 + [clutch 1 stuck] + 2 [clutch 2 stuck]."""
    return 1 + (combo[0] == STUCK) + 2 * (combo[1] == STUCK)


class Gearbox:
    """Parameters, full-coordinate matrices and the per-mode reduced models."""

    def __init__(self, params: dict | None = None):
        p = chariot_parameters(params)
        self.p = p
        n12, n34, n56 = p["n12"], p["n34"], p["n56"]
        self.M = np.array([2.0 * (p["J_m"] + p["J_g1"]) + n12 ** 2 * p["J_g2"], p["J_cd1"],
                           p["J_cf1"] + p["J_g3"] + n34 ** 2 * p["J_g4"], p["J_cd2"],
                           p["J_cf2"] + p["J_g6"] + p["J_g5"] / n56 ** 2, p["J_L"]])
        self.B = np.array([[-n12, -1.0, 0, 0, 0, 0],       # phi_g2 - phi_cd1
                           [0, -1.0, 0, 1.0, 0, 0],        # phi_cd2 - phi_cd1
                           [0, 0, n34, 0, -1.0 / n56, 0],  # phi_g5 - phi_g4
                           [0, 0, 0, 0, -1.0, 1.0]])       # phi_L - phi_cf2
        self.k = np.array([p["k_mc1"], p["k_c1c2"], p["k_sl"], p["k_c2L"]])
        self.K = self.B.T @ (self.k[:, None] * self.B)
        self.xi = p["xi_s"]
        self.cg = p["cgeo"]
        self.kfn = p["k_fn"]
        self.Lc, self.Rc = p["L_c"], p["R_c"]
        self.tol_w = EVENT_TOL * 1.0                               # nominal slip speed 1 rad/s
        self.tol_fn = EVENT_TOL * p["f_nmax"]
        self.tol_tau = EVENT_TOL * p["f_nmax"] * p["mu_k"] * p["cgeo"]
        self._struct = {}
        self._modes = {}

    # ---- per-structure matrices (which clutches are stuck) --------------------------------
    def structure(self, s1: bool, s2: bool):
        """Speed coordinates v with qd = T v: [Omega_m, Omega_cd1, (w1), Omega_cd2, (w2), Omega_L],
        w_j = Omega_cfj - Omega_cdj present while clutch j is not stuck (its column dropped when
        stuck merges disk and flange). Slip speeds as coordinates let the integrator control
        their error directly (not as a difference of two ~20 rad/s speeds)."""
        key = (s1, s2)
        S = self._struct.get(key)
        if S is not None:
            return S
        E = np.eye(6)
        cols, wcol = [E[0], E[1] + E[2]], {}
        if not s1:
            wcol[0] = len(cols)
            cols.append(E[2])
        cols.append(E[3] + E[4])
        if not s2:
            wcol[1] = len(cols)
            cols.append(E[4])
        cols.append(E[5])
        T = np.column_stack(cols)
        M = np.diag(self.M)
        Mr = T.T @ M @ T
        Mri = np.linalg.inv(Mr)
        BK = self.B.T * self.k                         # B^T diag(k): 6 x 4
        # generalized forces per unit [2 T_m, T_L, T_c1, T_c2] in full coordinates
        Fg = np.column_stack([E[0], -E[5], E[1] - E[2], E[3] - E[4]])
        S = dict(T=T, nv=T.shape[1], wcol=wcol, BT=self.B @ T,
                 Vth=-Mri @ T.T @ BK,                              # vdot from theta
                 Vv=-self.xi * Mri @ T.T @ BK @ self.B @ T,        # vdot from v (damping)
                 VF=Mri @ T.T @ Fg, P=Mri @ T.T @ M, BK=BK, BKBT=BK @ self.B @ T)
        self._struct[key] = S
        return S

    def mode(self, combo) -> "Mode":
        m = self._modes.get(combo)
        if m is None:
            m = Mode(self, combo)
            self._modes[combo] = m
        return m

    # ---- full <-> mode state ------------------------------------------------------------
    # full state: [theta(4), qd(6), I_m, int_e, i1, i2]
    def to_mode(self, combo, full):
        S = self.structure(combo[0] == STUCK, combo[1] == STUCK)
        return np.concatenate([full[:4], S["P"] @ full[4:10], full[10:]])

    def to_full(self, combo, y):
        """Full state(s) from a mode state y (1-D, or 2-D with one column per sample)."""
        S = self.structure(combo[0] == STUCK, combo[1] == STUCK)
        nv = S["nv"]
        return np.concatenate([y[:4], S["T"] @ y[4:4 + nv], y[4 + nv:]])


class Mode:
    """One combination of clutch modes.

    The RHS is affine in the extended vector ``ye = [y, T_L, T_c1, T_c2, 1, t]`` (the nonlinear
    forces and the time enter linearly): ``ydot = Ax @ ye``, the unclipped PID voltage
    ``V = vx @ ye`` and the stuck torques ``T_cj = tx[j] @ ye``; only T_L(Omega_L) and the sliding
    torques T_cj(w_j, i_j) are evaluated per call. Jacobian: ``A + N dF/dy`` (three sparse
    columns)."""

    def __init__(self, gb: Gearbox, combo):
        self.gb, self.combo = gb, tuple(combo)
        p = gb.p
        S = gb.structure(combo[0] == STUCK, combo[1] == STUCK)
        self.S = S
        nv = S["nv"]
        n = 8 + nv
        self.nv, self.n = nv, n
        self.iI, self.iz, self.i1, self.i2 = 4 + nv, 5 + nv, 6 + nv, 7 + nv
        self.im, self.iL = 4, 3 + nv                      # Omega_m, Omega_L
        self.iw = {j: 4 + c for j, c in S["wcol"].items()}  # slip speeds of unstuck clutches
        iF, i1c = n, n + 3                                 # ye: F (3), constant 1, time
        ne = n + 5
        # vdot = Vx @ ye (mass-matrix solve of the mode, done once here)
        Vx = np.zeros((nv, ne))
        Vx[:, :4] = S["Vth"]
        Vx[:, 4:4 + nv] = S["Vv"]
        Vx[:, self.iI] = 2.0 * p["k_mt"] * S["VF"][:, 0]
        Vx[:, iF:iF + 3] = S["VF"][:, 1:4]
        Ax = np.zeros((n, ne))
        Ax[:4, 4:4 + nv] = S["BT"]                         # thetad = B T v
        Ax[4:4 + nv] = Vx
        # PID (Eq. 12b, ideal derivative of the measured speed): V = kp e + kI int_e - kd wm_dot
        vx = -p["kd"] * Vx[0]
        vx[self.im] -= p["kp"]
        vx[self.iz] += p["kI"]
        vx[i1c] += p["kp"] * p["Omega_set"]
        self.vx = vx
        Lm = p["L_m"]
        Ax[self.iI] = vx / Lm                              # L_m dI/dt = V - R_m I - k_mb w_m
        Ax[self.iI, self.iI] -= p["R_m"] / Lm
        Ax[self.iI, self.im] -= p["k_mb"] / Lm
        Ax[self.iz, self.im] = -1.0                        # d int_e/dt = Omega_set - w_m
        Ax[self.iz, i1c] = p["Omega_set"]
        for ii in (self.i1, self.i2):                      # L_c di/dt = V_c(t) - R_c i
            Ax[ii, ii] = -gb.Rc / gb.Lc
        self.Ax0 = Ax                                      # voltage columns set per segment
        self.Ax = Ax.copy()
        self.A, self.N = Ax[:, :n], Ax[:, iF:iF + 3]
        self.Lm, self.Vmax = Lm, p["V_m_max"]
        # stuck torque of clutch j: disk row of Eq. 8, T_c = J_d qdd_d + (B^T k (theta + xi thetad))_d
        self.tx = {}
        for j in (0, 1):
            if combo[j] == STUCK:
                d = DISK[j]
                row = gb.M[d] * S["T"][d] @ Vx
                row[:4] += S["BK"][d]
                row[4:4 + nv] += gb.xi * S["BKBT"][d]
                self.tx[j] = row
        # sliding clutches: (F index 1|2, sign, slip index, current index)
        self.sliding = [(j + 1, 1.0 if combo[j] == FORWARD else -1.0, self.iw[j], self.i1 + j)
                        for j in (0, 1) if combo[j] in (FORWARD, BACKWARD)]
        self.mu_s, self.mu_k, self.wstb, self.delta = p["mu_s"], p["mu_k"], p["Omega_stb"], p["delta"]
        self.kc = gb.cg * gb.kfn                            # T = kc i^2 mu
        self.TLset, self.Vd = p["T_Lset"], p["V_d"]
        # state nominal values for the absolute tolerance: twists 1e-3 rad, speeds 10 rad/s, slip
        # speeds 1e-5 rad/s (their noise must stay below the 2e-10 rad/s event threshold), I_m 1 A,
        # int_e 100 rad, coil currents 1 A
        vs = np.full(nv, 10.0)
        vs[list(S["wcol"].values())] = 1e-5
        self.atol_scale = np.concatenate([np.full(4, 1e-3), vs, [1.0, 100.0, 1.0, 1.0]])

    def set_voltages(self, a, b):
        """Coil voltages V_j(t) = a_j + b_j t on the present segment."""
        Lc = self.gb.Lc
        n = self.n
        for k, ii in enumerate((self.i1, self.i2)):
            self.Ax[ii, n + 3] = a[k] / Lc
            self.Ax[ii, n + 4] = b[k] / Lc

    # ---- friction law -----------------------------------------------------------------------
    def _mu(self, w):
        """mu(w) and dmu/dw (scalar) for the slip speed w in the mode's sliding direction (Eq. 15).
        Past the switching surface (w < 0, reached only by rejected steps, Newton iterates and
        the <= 2e-10 rad/s overshoot before a lock event) mu is held at mu(0) = mu_s rather than
        continuing exp(+|w|/Omega_stb): bounded, so BDF's predictor cannot blow it up."""
        if w <= 0.0:
            return self.mu_s, 0.0
        ds = self.mu_s - self.mu_k
        x = w / self.wstb
        if self.delta == 1.0:
            e = math.exp(-x)
            return self.mu_k + ds * e, -ds * e / self.wstb
        e = math.exp(-x ** self.delta)
        return self.mu_k + ds * e, -ds * e * self.delta * x ** (self.delta - 1.0) / self.wstb

    def ext(self, t, y):
        """Extended vector ye = [y, T_L, T_c1, T_c2, 1, t] (y 1-D, or 2-D with columns)."""
        n = self.n
        if y.ndim == 1:
            ye = np.empty(n + 5)
            ye[:n] = y
            ye[n] = self.TLset * math.tanh(self.Vd * y[self.iL])
            ye[n + 1] = ye[n + 2] = 0.0
            for j, s, iw, ii in self.sliding:
                i = y[ii]
                ye[n + j] = s * self.kc * i * i * self._mu(s * y[iw])[0]
            ye[n + 3] = 1.0
            ye[n + 4] = t
            return ye
        k = y.shape[1]
        ye = np.zeros((n + 5, k))
        ye[:n] = y
        ye[n] = self.TLset * np.tanh(self.Vd * y[self.iL])
        for j, s, iw, ii in self.sliding:
            w = s * y[iw]
            x = np.maximum(w, 0.0) / self.wstb
            mu = self.mu_k + (self.mu_s - self.mu_k) * np.exp(-x ** self.delta)
            ye[n + j] = s * self.kc * y[ii] ** 2 * mu
        ye[n + 3] = 1.0
        ye[n + 4] = t
        return ye

    def dforces(self, y):
        """Nonzero entries of dF/dy: [(F row, state column, value)] (y 1-D)."""
        th = math.tanh(self.Vd * y[self.iL])
        out = [(0, self.iL, self.TLset * self.Vd * (1.0 - th * th))]
        for j, s, iw, ii in self.sliding:
            mu, dmu = self._mu(s * y[iw])
            i = y[ii]
            out.append((j, ii, 2.0 * s * self.kc * i * mu))
            out.append((j, iw, self.kc * i * i * dmu))     # d(s kc i^2 mu(s w))/dw
        return out

    # ---- RHS and Jacobian -------------------------------------------------------------------
    def rhs(self, t, y):
        ye = self.ext(t, y)
        out = self.Ax @ ye
        V = self.vx @ ye
        if y.ndim == 1:
            if abs(V) > self.Vmax:
                out[self.iI] += (math.copysign(self.Vmax, V) - V) / self.Lm
        elif np.any(np.abs(V) > self.Vmax):
            out[self.iI] += (np.clip(V, -self.Vmax, self.Vmax) - V) / self.Lm
        return out

    def jac(self, t, y):
        J = self.A.copy()
        N = self.N
        for r, col, val in self.dforces(y):
            J[:, col] += N[:, r] * val
        V = self.vx @ self.ext(t, y)
        if abs(V) > self.Vmax:                             # clipped: V no longer depends on y
            dV = self.vx[:self.n].copy()
            for r, col, val in self.dforces(y):
                dV[col] += self.vx[self.n + r] * val
            J[self.iI] -= dV / self.Lm
        return J

    def motor_voltage(self, t, y):
        """(clipped, unclipped) PID output [V]."""
        V = self.vx @ self.ext(t, y)
        return np.clip(V, -self.Vmax, self.Vmax), V

    def stuck_torque(self, t, y, j):
        return self.tx[j] @ self.ext(t, y)

    # ---- invariants and events ------------------------------------------------------------
    def invariants(self, t, y, with_rates=False):
        """[(clutch j, g, tol, dg/dt)] of every clutch's present mode (g >= 0 must hold)."""
        gb = self.gb
        ye = self.ext(t, y)
        if with_rates:
            ydot = self.rhs(t, y)
            Fdot = np.zeros(3)
            for r, col, val in self.dforces(y):
                Fdot[r] += val * ydot[col]
        out = []
        for j in (0, 1):
            code = self.combo[j]
            ii = self.i1 + j
            fn = gb.kfn * y[ii] ** 2
            fnd = 2.0 * gb.kfn * y[ii] * ydot[ii] if with_rates else 0.0
            if code == FREE:
                out.append((j, -fn, gb.tol_fn, -fnd))
                continue
            out.append((j, fn, gb.tol_fn, fnd))
            if code in (FORWARD, BACKWARD):
                s = 1.0 if code == FORWARD else -1.0
                iw = self.iw[j]
                out.append((j, s * y[iw], gb.tol_w, s * ydot[iw] if with_rates else 0.0))
            else:
                tx = self.tx[j]
                tau = tx @ ye
                cap = self.mu_s * gb.cg * fn
                if with_rates:
                    taud = tx[:self.n] @ ydot + tx[self.n:self.n + 3] @ Fdot
                    capd = self.mu_s * gb.cg * fnd
                else:
                    taud = capd = 0.0
                out.append((j, cap - tau, gb.tol_tau, capd - taud))
                out.append((j, cap + tau, gb.tol_tau, capd + taud))
        return out

    def events(self):
        """Terminal events [(clutch j, kind, function)]: an invariant g falling through -2 tol."""
        gb = self.gb
        evs = []
        kfn, tf = gb.kfn, 2.0 * gb.tol_fn
        for j in (0, 1):
            code = self.combo[j]
            ii = self.i1 + j
            if code == FREE:
                evs.append((j, "engage", lambda t, y, ii=ii: tf - kfn * y[ii] * y[ii]))
                continue
            evs.append((j, "release", lambda t, y, ii=ii: kfn * y[ii] * y[ii] + tf))
            if code in (FORWARD, BACKWARD):
                s, tw = (1.0 if code == FORWARD else -1.0), 2.0 * gb.tol_w
                evs.append((j, "lock", lambda t, y, s=s, tw=tw, iw=self.iw[j]: s * y[iw] + tw))
            else:
                tx, c, tt = self.tx[j], self.mu_s * gb.cg * kfn, 2.0 * gb.tol_tau
                evs.append((j, "unlock+", lambda t, y, ii=ii, tx=tx, c=c, tt=tt:
                            c * y[ii] * y[ii] - tx @ self.ext(t, y) + tt))
                evs.append((j, "unlock-", lambda t, y, ii=ii, tx=tx, c=c, tt=tt:
                            c * y[ii] * y[ii] + tx @ self.ext(t, y) + tt))
        for _, _, fn in evs:
            fn.terminal = True
            fn.direction = -1
        return evs


@dataclass
class Result:
    """Sampled results (1 ms grid plus the event instants) and bookkeeping."""

    scenario: str
    method: str
    time: np.ndarray
    output_speed_rpm: np.ndarray
    output_torque_lbin: np.ndarray
    motor_current_A: np.ndarray
    motor_speed_rpm: np.ndarray
    mode: np.ndarray
    v_clutch_low_V: np.ndarray
    v_clutch_high_V: np.ndarray
    motor_voltage_V: np.ndarray
    events: list = field(default_factory=list)      # (time, clutch 1|2, from, to)
    wall_s: float = 0.0
    nfev: int = 0
    njev: int = 0
    nlu: int = 0
    n_segments: int = 0
    steady_drift: float = float("nan")               # max |y(3 s) - y(0)| / scale
    max_abs_pid_voltage: float = 0.0                 # before the +-V_m_max clip
    final_state: np.ndarray | None = None            # full state at t_end
    final_combo: tuple = ()

    @property
    def n_switches(self):
        return len(self.events)


def voltage_profile(scenario, p):
    """Clutch voltages (V1 low, V2 high) as piecewise-linear pieces [(t0, t1, a, b)]: V = a + b t."""
    t0, tr, tend, V = p["t_shift"], p["t_ramp"], p["t_end"], p["V_cmax"]
    t1 = t0 + tr
    if scenario == "upshift":
        V1 = [(V, 0.0), (V * t1 / tr, -V / tr), (0.0, 0.0)]
        V2 = [(0.0, 0.0), (-V * t0 / tr, V / tr), (V, 0.0)]
    elif scenario == "downshift":
        V2 = [(V, 0.0), (V * t1 / tr, -V / tr), (0.0, 0.0)]
        V1 = [(0.0, 0.0), (-V * t0 / tr, V / tr), (V, 0.0)]
    else:
        raise ValueError(f"unknown scenario {scenario!r} (upshift, downshift)")
    bounds = [(0.0, t0), (t0, t1), (t1, tend)]
    return [(a, b, (V1[k][0], V2[k][0]), (V1[k][1], V2[k][1])) for k, (a, b) in enumerate(bounds)]


class Simulation:
    """Event-driven integration with mode resolution (see module docstring)."""

    def __init__(self, gb: Gearbox, method="Radau", rtol=1e-7, atol=None, dt=1e-3):
        self.gb, self.method, self.rtol = gb, method, rtol
        self.atol = rtol if atol is None else atol
        self.dt = dt
        self.seg_a = np.zeros(2)
        self.seg_b = np.zeros(2)

    def _mode(self, combo):
        m = self.gb.mode(combo)
        m.set_voltages(self.seg_a, self.seg_b)
        return m

    # ---- consistency check and breadth-first resolution (as gearlib.simulate.resolve) -----
    def bad(self, combo, t, full):
        m = self._mode(combo)
        y = self.gb.to_mode(combo, full)
        bad = set()
        for j, g, tol, gd in m.invariants(t, y, True):
            if not np.isfinite(g):
                bad.add(j)
            elif g > tol:
                continue
            elif g >= -tol and gd >= -tol:
                continue
            else:
                bad.add(j)
        return bad

    def resolve(self, t, full, combo, budget=64):
        start = tuple(combo)
        frontier, seen = deque([start]), {start}
        while frontier and budget > 0:
            budget -= 1
            C = frontier.popleft()
            bad = self.bad(C, t, full)
            if not bad:
                return C
            for k in sorted(bad):
                for code in SUCCESSORS[C[k]]:
                    C2 = C[:k] + (code,) + C[k + 1:]
                    if C2 not in seen:
                        seen.add(C2)
                        frontier.append(C2)
        raise RuntimeError(f"no consistent clutch mode at t = {t:.9g} s from {start}")

    # ---- steady state ---------------------------------------------------------------------
    def steady_state(self, combo, V):
        """Full state with Omega_m = Omega_set, coil currents V/R_c and all rates zero: Newton on
        (theta, speeds other than Omega_m, I_m, int_e) with the analytic Jacobian."""
        gb, p = self.gb, self.gb.p
        self.seg_a[:], self.seg_b[:] = V, 0.0
        m = self._mode(combo)
        S = m.S
        y = np.zeros(m.n)
        # kinematic speeds for Omega_m = Omega_set
        wm = p["Omega_set"]
        q = np.zeros(6)
        q[0] = wm
        q[1] = q[3] = -p["n12"] * wm
        if combo[0] == STUCK:
            q[2] = q[1]
            q[4] = p["n34"] * p["n56"] * q[2]
        else:
            q[4] = q[3]
            q[2] = q[4] / (p["n34"] * p["n56"])
        q[5] = q[4]
        y[4:4 + m.nv] = S["P"] @ q
        y[m.i1], y[m.i2] = V[0] / gb.Rc, V[1] / gb.Rc
        y[m.iz] = p["k_mb"] * wm / p["kI"]              # guess: V_m ~ back EMF
        unk = np.r_[0:4, [i for i in range(4, 4 + m.nv) if i != m.im], m.iI, m.iz]
        res = np.r_[0:4 + m.nv, m.iI]
        for _ in range(50):
            f = m.rhs(0.0, y)[res]
            if np.max(np.abs(f)) < 1e-13 * max(1.0, np.max(np.abs(y))):
                break
            J = m.jac(0.0, y)[np.ix_(res, unk)]
            y[unk] -= np.linalg.solve(J, f)
        else:
            raise RuntimeError("steady state did not converge")
        return gb.to_full(combo, y)

    # ---- main loop ------------------------------------------------------------------------
    def run(self, scenario):
        gb, p = self.gb, self.gb.p
        pieces = voltage_profile(scenario, p)
        combo = (STUCK, FREE) if scenario == "upshift" else (FREE, STUCK)
        wall0 = _time.perf_counter()
        full = self.steady_state(combo, np.array(pieces[0][2]))
        full0 = full.copy()
        grid = np.arange(0.0, p["t_end"] + 0.5 * self.dt, self.dt)
        T, Y, MODE, VM = [], [], [], []
        vmax = 0.0
        events = []
        nfev = njev = nlu = nseg = 0
        drift = float("nan")
        for k, (ta, tb, a, b) in enumerate(pieces):
            self.seg_a[:], self.seg_b[:] = a, b
            t = ta
            new = self.resolve(t, full, combo)
            self._record_switch(events, t, combo, new)
            combo = new
            while True:
                m = self._mode(combo)
                y0 = gb.to_mode(combo, full)
                evs = m.events()
                te_grid = grid[(grid > t) & (grid < tb)]
                sol = solve_ivp(m.rhs, (t, tb), y0, method=self.method, t_eval=np.r_[t, te_grid, tb],
                                events=[e[2] for e in evs], jac=m.jac, vectorized=True,
                                rtol=self.rtol, atol=self.atol * m.atol_scale)
                nseg += 1
                nfev += sol.nfev
                njev += sol.njev
                nlu += sol.nlu
                if sol.status < 0:
                    raise RuntimeError(f"solve_ivp failed at t = {sol.t[-1]:.9g}: {sol.message}")
                T.append(sol.t)
                Y.append(gb.to_full(combo, sol.y).T)
                MODE.append(np.full(sol.t.size, paper_mode(combo)))
                Vc, Vu = m.motor_voltage(sol.t, sol.y)
                VM.append(Vc)
                vmax = max(vmax, float(np.max(np.abs(Vu))))
                if sol.status == 1:
                    hit = [i for i, te in enumerate(sol.t_events) if te.size]
                    i = min(hit, key=lambda i: sol.t_events[i][0])
                    t = float(sol.t_events[i][0])
                    ye = sol.y_events[i][0]
                    full = gb.to_full(combo, ye)
                    T.append(np.array([t]))
                    Y.append(full[None, :])
                    MODE.append(np.array([paper_mode(combo)]))
                    VM.append(np.atleast_1d(m.motor_voltage(t, ye)[0]))
                    new = self.resolve(t, full, combo)
                    if new == combo:
                        raise RuntimeError(f"event {evs[i][1]} of clutch {evs[i][0] + 1} at t = "
                                           f"{t:.9g} s left the mode {combo} unchanged")
                    self._record_switch(events, t, combo, new)
                    combo = new
                    if len(events) > 20000:
                        raise RuntimeError("more than 20000 switches: chattering without progress?")
                else:
                    full = gb.to_full(combo, sol.y[:, -1])
                    break
            if k == 0:
                drift = float(np.max(np.abs(full - full0) /
                                     np.maximum(np.abs(full0), np.r_[np.full(4, 1e-3), np.ones(10)])))
        wall = _time.perf_counter() - wall0
        return self._result(scenario, T, Y, MODE, VM, events, wall, nfev, njev, nlu, nseg, drift,
                            vmax, full, combo, pieces)

    @staticmethod
    def _record_switch(events, t, old, new):
        for j in (0, 1):
            if old[j] != new[j]:
                events.append((t, j + 1, CODE_NAME[old[j]], CODE_NAME[new[j]]))

    def _result(self, scenario, T, Y, MODE, VM, events, wall, nfev, njev, nlu, nseg, drift,
                vmax, full, combo, pieces):
        gb = self.gb
        t = np.concatenate(T)
        Y = np.concatenate(Y)
        qd = Y[:, 4:10]
        thd = qd @ gb.B.T
        torque = gb.k[3] * (Y[:, 3] + gb.xi * thd[:, 3])      # k_c2L (theta + xi thetad) [N m]
        V1 = np.zeros_like(t)
        V2 = np.zeros_like(t)
        for ta, tb, a, b in pieces:
            sel = (t >= ta) & (t <= tb)
            V1[sel] = a[0] + b[0] * t[sel]
            V2[sel] = a[1] + b[1] * t[sel]
        return Result(scenario, self.method, t, -qd[:, 5] * RPM, torque * LBIN, Y[:, 10],
                      qd[:, 0] * RPM, np.concatenate(MODE), V1, V2, np.concatenate(VM), events,
                      wall, nfev, njev, nlu, nseg, drift, vmax, full, combo)


def simulate(scenario, method="Radau", rtol=1e-7, atol=None, params=None, dt=1e-3) -> Result:
    """Run the ``"upshift"`` or ``"downshift"`` scenario (0-8 s, shift 3-4 s)."""
    gb = Gearbox(params)
    return Simulation(gb, method, rtol, atol, dt).run(scenario)


def simulate_upshift(method="Radau", rtol=1e-7, atol=None, params=None, dt=1e-3) -> Result:
    """Low -> high gear: V1 24 -> 0 V, V2 0 -> 24 V over [3, 4] s, starting in low-gear steady
    state (clutch 1 stuck, clutch 2 free). See :class:`Result` for the signals."""
    return simulate("upshift", method, rtol, atol, params, dt)


def simulate_downshift(method="Radau", rtol=1e-7, atol=None, params=None, dt=1e-3) -> Result:
    """High -> low gear: V2 24 -> 0 V, V1 0 -> 24 V over [3, 4] s, starting in high-gear steady
    state (clutch 2 stuck, clutch 1 free)."""
    return simulate("downshift", method, rtol, atol, params, dt)


def _main():
    for scenario in ("upshift", "downshift"):
        for method in ("Radau", "BDF"):
            r = simulate(scenario, method)
            ev = ", ".join(f"{t:.6f} c{c} {a}->{b}" for t, c, a, b in r.events[:6])
            print(f"{scenario:9s} {method:5s} wall {r.wall_s:7.3f} s  switches {r.n_switches:4d}  "
                  f"final output {r.output_speed_rpm[-1]:9.4f} rpm  mode {r.mode[-1]}  "
                  f"nfev {r.nfev} njev {r.njev} nlu {r.nlu} segments {r.n_segments}  "
                  f"steady drift {r.steady_drift:.1e}")
            print(f"    first events: {ev}")


if __name__ == "__main__":
    _main()
