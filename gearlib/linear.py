"""Linear models of one mode: mass, damping and stiffness matrices, and state-space form.

**Second-order form from the energy declarations.** Components declare ``stored_energy()``
(kinetic ``J w^2/2``, potential ``c phi_rel^2/2``, magnetic ``L i^2/2``) and
``dissipated_power()`` (``d w_rel^2``, ``R i^2``, friction ...). In a mode every variable is a
function of that mode's states (``dae.red.value``), which split into

- *positions* ``p``: states whose derivative is another state (``dae.red.position_states``),
- *speeds* ``v = dp/dt``: those other states, in the same order,
- the rest (currents, controller integrators, ...), which are not mechanical.

For coordinates ``q`` chosen by the user (names of angle variables, e.g. ``cd1.phi``) the mode
gives ``q = A p + b`` with ``A`` constant; it must be square and invertible on the positions
(otherwise :class:`LinearisationError` says which coordinates are missing or dependent). Then
``qdot = A v`` and, with ``T`` the stored energy terms that depend on speeds, ``V`` those that
depend on positions and ``R = P/2`` half the dissipated power of the linear viscous elements:

    M = d2T/dqdot2 = A^-T (d2T/dv2) A^-1          [kg.m2]
    K = d2V/dq2    = A^-T (d2V/dp2) A^-1          [N.m/rad]
    C = d2R/dqdot2 = A^-T (d2(P/2)/dv2) A^-1      [N.m.s/rad]   (Rayleigh)

A dissipation term enters ``C`` only if it is a quadratic form in the speeds with constant
coefficients (a linear damper); friction, tanh loads and other nonlinear dissipation are left
out and listed in ``MechanicalMatrices.nonlinear_dissipation`` (they are generalized forces of
the mode; :func:`state_space` linearises them). Terms on non-mechanical states only (magnetic
energy, resistor losses) are listed in ``non_mechanical`` and do not enter the matrices.

**State-space form.** :func:`state_space` gives ``A = df/dx``, ``B = df/du`` (``u``: chosen free
parameters, e.g. a set point), ``C = dy/dx``, ``D = dy/du`` for chosen output variables at an
operating point of one mode, ``x' = f(x, u)``, ``y = h(x, u)``.

Modes are given as for :func:`gearlib.steady.steady_state`: ``{component: code}`` (elements not
named take their first start mode) or the full combination tuple.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .errors import GearlibError, did_you_mean
from .symbolic import segment_time, time as TIME

__all__ = ["LinearisationError", "MechanicalMatrices", "StateSpace", "mechanical_matrices",
           "state_space", "mode_dae"]


class LinearisationError(GearlibError):
    """The requested linear model cannot be formed (coordinates, mode or energy terms)."""


# ---- model, mode and operating point ---------------------------------------------------------
def _manager(obj):
    """(FlatSystem, ModeManager) of a Simulator, a FlatSystem or a Model."""
    if hasattr(obj, "modes") and hasattr(obj, "flat"):
        return obj.flat, obj.modes
    from .flatten import FlatSystem
    from .modes import ModeManager
    flat = obj if isinstance(obj, FlatSystem) else FlatSystem(obj)
    return flat, ModeManager(flat)


def _combo(m, mode):
    return m.combo(mode, what="mode", error=LinearisationError)


def mode_dae(sim, mode):
    """The reduced DAE of ``mode`` ({component: code} or a combination tuple)."""
    _, m = _manager(sim)
    return m.dae(_combo(m, mode))


def _point(flat, m, dae, params, at, t):
    """Numeric (x, c) of an operating point.

    ``at``: None (all states zero), {variable name: value} for all model variables (as
    :func:`gearlib.steady.steady_state` returns; held values are captured from it) or for some
    states only (the others zero, held values zero)."""
    pv, _ = flat.parameter_values(params)
    holds = np.zeros(m.nh)
    x = np.zeros(dae.nx)
    if at is not None:
        at = dict(at)
        index = {n: k for k, n in enumerate(m.var_names)}
        unknown = [n for n in at if n not in index]
        if unknown:
            raise LinearisationError(f"operating point names unknown variables {unknown[:5]}"
                                     + did_you_mean(unknown[0], m.var_names))
        if len(at) == len(index):
            V = np.array([at[n] for n in m.var_names], dtype=float)
            holds = m.hold_values(V, pv) if m.nh else holds
            x = dae.state_from_values(V).astype(float)
        else:
            names = dae.state_names
            for n, val in at.items():
                if n not in names:
                    raise LinearisationError(
                        f"operating point: {n} is not a state of mode {m.describe(dae.combo)} "
                        f"(give all variables, e.g. a steady_state() result, or states only: "
                        f"{', '.join(names)})")
                x[names.index(n)] = float(val)
    c = np.concatenate([pv, holds])
    return x, c


def _variable(flat, name):
    for v in flat.variables:
        if v.full_name == name:
            return v
    raise LinearisationError(f"no variable {name!r} in the model"
                             + did_you_mean(name, [v.full_name for v in flat.variables]))


def _numeric(expr, syms, vals):
    """Evaluate an SX expression with the symbols ``syms`` (list of SX vectors) at ``vals``."""
    f = ca.Function("f", [ca.vertcat(*syms)], [ca.densify(ca.SX(expr))])
    return np.array(f(np.concatenate([np.atleast_1d(np.asarray(v, dtype=float)) for v in vals])))


# ---- mass, damping and stiffness matrices ----------------------------------------------------
@dataclass
class MechanicalMatrices:
    """``M qdd + C qd + K q = Q`` of one mode in the coordinates ``q`` (SI units)."""

    q: list                  #: coordinate names
    M: np.ndarray            #: mass matrix d2T/dqdot2
    C: np.ndarray            #: damping matrix d2(P_diss/2)/dqdot2 (linear viscous elements)
    K: np.ndarray            #: stiffness matrix d2V/dq2
    mode: str                #: the mode, as text
    positions: list          #: names of the mode's position states p
    speeds: list             #: names of its speed states v = dp/dt
    A: np.ndarray            #: q = A p + b
    nonlinear_dissipation: list = field(default_factory=list)  #: components left out of C
    non_mechanical: list = field(default_factory=list)   #: energy terms without speeds/positions

    def natural_frequencies(self):
        """Undamped natural frequencies [Hz], sorted (rigid-body modes give 0)."""
        w2 = np.linalg.eigvals(np.linalg.solve(self.M, self.K)).real
        scale = max(float(np.max(np.abs(w2))), 1e-300)
        w2 = np.where(np.abs(w2) < 1e-9 * scale, 0.0, w2)
        return np.sort(np.sqrt(np.maximum(w2, 0.0)) / (2.0 * np.pi))


def _split_states(dae, what):
    """(positions, speeds, others): index lists into the mode's states."""
    pos = list(dae.red.position_states)
    index = {dae.x[k].element_hash(): k for k in range(dae.nx)}
    spd = [index[dae.xdot[k].element_hash()] for k in pos]
    if len(set(spd)) != len(spd) or set(spd) & set(pos):
        raise LinearisationError(f"{what}: the derivatives of the position states are not "
                                 f"distinct speed states; no second-order form")
    rest = [k for k in range(dae.nx) if k not in pos and k not in spd]
    return pos, spd, rest


def _terms(flat, dae, kind):
    """[(component name, expression in the mode)] of the non-zero energy declarations."""
    out = []
    for comp in flat.components:
        e = comp.stored_energy() if kind == "stored" else comp.dissipated_power()
        if kind != "stored" and getattr(comp, "use_heat_port", False) and hasattr(comp, "loss"):
            e = comp.loss()  # the loss leaves as heat (a heat port): it still damps the motion
        if isinstance(e, (int, float)) and e == 0:
            continue
        expr = dae.to_mode(flat.substitute_bound(e))
        if expr.is_zero():
            continue
        out.append((comp.describe(), expr))
    return out


def _vanishes(expr, syms, vals, trials=3):
    """Is ``expr`` zero: structurally, or numerically at ``vals`` and at random points?"""
    expr = ca.simplify(ca.SX(expr))
    if all(ca.SX(expr[k]).is_zero() for k in range(expr.numel())):
        return True
    rng = np.random.default_rng(0)
    pts = [vals] + [[np.asarray(v, dtype=float) + rng.standard_normal(np.size(v)) for v in vals[:1]]
                    + list(vals[1:]) for _ in range(trials)]
    return all(np.max(np.abs(_numeric(expr, syms, pt)), initial=0.0) == 0.0 for pt in pts)


def _depends(expr, xs):
    return bool(xs.numel()) and ca.depends_on(expr, xs)


def mechanical_matrices(sim, mode, q, *, params=None, at=None, t=0.0) -> MechanicalMatrices:
    """Mass, damping and stiffness matrices of ``mode`` in the coordinates ``q``.

    ``sim``: Simulator, FlatSystem or Model; ``mode``: {component: code} or a combination;
    ``q``: names of angle-like variables (e.g. ``["motor1.rotor.phi", "cd1.phi"]``), velocities
    ``der(q)``; ``params``: parameter overrides; ``at``: operating point (see :func:`state_space`),
    needed only when an energy term is not quadratic in the states; ``t`` [s]: time for
    time-dependent terms. See the module docstring for the formulas and what is left out.
    """
    flat, m = _manager(sim)
    dae = m.dae(_combo(m, mode))
    what = f"mode {m.describe(dae.combo)}"
    if dae.nz:
        raise LinearisationError(f"{what} has implicit algebraic variables "
                                 f"({', '.join(dae.z_names)}); mechanical_matrices needs an "
                                 f"explicit mode")
    pos, spd, rest = _split_states(dae, what)
    x = dae.x
    xP = ca.vertcat(*[x[k] for k in pos]) if pos else ca.SX(0, 1)
    xS = ca.vertcat(*[x[k] for k in spd]) if spd else ca.SX(0, 1)
    xR = ca.vertcat(*[x[k] for k in rest]) if rest else ca.SX(0, 1)
    x0, c = _point(flat, m, dae, params, at, t)
    args = [x, m.c, TIME, segment_time]
    vals = [x0, c, [t], [t]]
    names = dae.state_names

    # ---- coordinates: q = A p + b, A square and invertible ----------------------------------
    q = list(q)
    if len(set(q)) != len(q):
        raise LinearisationError(f"coordinates repeat: {q}")
    qexpr = ca.vertcat(*[dae.red.value[_variable(flat, n)] for n in q])
    Jq = ca.jacobian(qexpr, x)
    if ca.depends_on(Jq, ca.vertcat(x, TIME)):
        bad = [n for k, n in enumerate(q) if ca.depends_on(Jq[k, :], ca.vertcat(x, TIME))]
        raise LinearisationError(f"{what}: coordinates {bad} are not affine in the states")
    Jn = _numeric(Jq, args, vals)
    for k, n in enumerate(q):
        other = [names[j] for j in range(dae.nx) if j not in pos and Jn[k, j] != 0.0]
        if other:
            raise LinearisationError(f"{what}: coordinate {n} depends on the non-position "
                                     f"states {other}; coordinates must be angles (positions)")
        if not np.any(Jn[k, pos]):
            raise LinearisationError(f"{what}: coordinate {n} does not depend on any position "
                                     f"state (it is constant in this mode)")
    A = Jn[:, pos] if pos else np.zeros((len(q), 0))
    pnames = [names[k] for k in pos]
    if A.shape[0] != A.shape[1]:
        raise LinearisationError(
            f"{what}: {len(q)} coordinates for {len(pos)} position states ({', '.join(pnames)}); "
            f"the map q -> positions must be square and invertible")
    rank = np.linalg.matrix_rank(A)
    if rank < len(q):
        U, s, Vt = np.linalg.svd(A)
        dep = U[:, -1]
        involved = [q[k] for k in range(len(q)) if abs(dep[k]) > 1e-8 * np.max(np.abs(dep))]
        free = Vt[-1]
        big = 1e-8 * np.max(np.abs(free))
        undetermined = [pnames[k] for k in range(len(pos)) if abs(free[k]) > big]
        raise LinearisationError(
            f"{what}: the coordinates are dependent (rank {rank} of {len(q)}): {involved} are "
            f"rigidly related in this mode, and the position states {undetermined} are not "
            f"determined by them")
    Ainv = np.linalg.inv(A)

    # ---- energy terms --------------------------------------------------------------------------
    kinetic, potential, non_mech = [], [], []
    for who, e in _terms(flat, dae, "stored"):
        dS, dP, dR = _depends(e, xS), _depends(e, xP), _depends(e, xR)
        if (dS or dP) and dR:
            raise LinearisationError(f"{what}: the stored energy of {who} couples mechanical and "
                                     f"non-mechanical states; no separate M and K")
        if dS and dP:
            raise LinearisationError(f"{what}: the stored energy of {who} depends on positions and "
                                     f"speeds together (configuration-dependent inertia); not "
                                     f"supported")
        (kinetic if dS else potential if dP else non_mech).append((f"{who}: stored energy", e))
    Tsum = ca.sum1(ca.vertcat(*[e for _, e in kinetic])) if kinetic else ca.SX(0)
    Vsum = ca.sum1(ca.vertcat(*[e for _, e in potential])) if potential else ca.SX(0)
    HT = ca.hessian(Tsum, xS)[0] if spd else ca.SX(0, 0)
    HV = ca.hessian(Vsum, xP)[0] if pos else ca.SX(0, 0)
    for H, label in ((HT, "kinetic"), (HV, "potential")):
        if at is None and H.numel() and ca.depends_on(H, x):
            raise LinearisationError(f"{what}: the {label} energy is not quadratic in the states; "
                                     f"give an operating point (at=...)")
    viscous, nonlinear = [], []
    for who, e in _terms(flat, dae, "dissipated"):
        if not _depends(e, xS):
            non_mech.append((f"{who}: dissipated power", e))
            continue
        H, g = ca.hessian(e, xS)
        # a quadratic form in the speeds: constant Hessian and no linear part (gradient zero at
        # zero speed, whatever the other states are)
        g0 = ca.substitute(g, xS, ca.DM.zeros(xS.numel()))
        if ca.depends_on(H, ca.vertcat(x, TIME)) or not _vanishes(g0, args, vals):
            nonlinear.append(who)
        else:
            viscous.append(H)
    HR = sum(viscous[1:], viscous[0]) * 0.5 if viscous else ca.SX.zeros(len(spd), len(spd))
    HTn, HVn, HRn = (_numeric(H, args, vals) if len(spd) else np.zeros((0, 0))
                     for H in (HT, HV, HR))
    tr = Ainv.T
    M = tr @ HTn @ Ainv
    K = tr @ HVn @ Ainv
    C = tr @ HRn @ Ainv

    def sym(X):
        return 0.5 * (X + X.T)

    return MechanicalMatrices(q, sym(M), sym(C), sym(K), m.describe(dae.combo), pnames,
                              [names[k] for k in spd], A, nonlinear, [w for w, _ in non_mech])


# ---- state-space linearisation ---------------------------------------------------------------
@dataclass
class StateSpace:
    """``dx' = A dx + B du``, ``dy = C dx + D du`` about (x0, u0) of one mode."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: list             #: state names (order of x)
    inputs: list             #: parameter names (order of u)
    outputs: list            #: output variable names (order of y)
    x0: np.ndarray
    u0: np.ndarray
    xdot0: np.ndarray        #: f(x0, u0): zero at an equilibrium (not for steady rotation)
    mode: str

    def eigenvalues(self):
        """Eigenvalues of A [1/s]."""
        return np.linalg.eigvals(self.A)


def state_space(sim, mode, *, at=None, inputs=(), outputs=(), params=None, t=0.0) -> StateSpace:
    """Jacobian linearisation of ``mode`` at an operating point.

    ``at``: None (states zero), a {variable: value} dict for every variable (e.g. a
    :func:`gearlib.steady.steady_state` result; held values of stuck elements are captured from
    it) or {state name: value} for some states; ``inputs``: names of free parameters taken as
    inputs ``u``; ``outputs``: variable names ``y``; ``params``: parameter overrides; ``t`` [s]:
    time (also selects the segment of piecewise inputs). Implicit algebraic variables are
    eliminated with the implicit function theorem.
    """
    flat, m = _manager(sim)
    dae = m.dae(_combo(m, mode))
    x0, c = _point(flat, m, dae, params, at, t)
    inputs, outputs = list(inputs), list(outputs)
    iu = []
    for n in inputs:
        if n not in flat.param_index:
            raise LinearisationError(f"input {n!r} is not a free parameter of the model"
                                     + did_you_mean(n, flat.param_index))
        iu.append(flat.param_index[n])
    u = ca.vertcat(*[m.c[i] for i in iu]) if iu else ca.SX(0, 1)
    yexpr = ca.vertcat(*[dae.red.value[_variable(flat, n)] for n in outputs]) if outputs \
        else ca.SX(0, 1)
    x, z = dae.x, dae.z
    f, y = dae.xdot, yexpr
    fx, fu, yx, yu = (ca.jacobian(f, x), ca.jacobian(f, u), ca.jacobian(y, x), ca.jacobian(y, u))
    if dae.nz:
        g = dae.alg
        gz = ca.jacobian(g, z)
        zx = -ca.solve(gz, ca.jacobian(g, x))
        zu = -ca.solve(gz, ca.jacobian(g, u))
        fz, yz = ca.jacobian(f, z), ca.jacobian(y, z)
        fx, fu = fx + ca.mtimes(fz, zx), fu + ca.mtimes(fz, zu)
        yx, yu = yx + ca.mtimes(yz, zx), yu + ca.mtimes(yz, zu)
    F = ca.Function("lin", [x, z, m.c, TIME, segment_time],
                    [ca.densify(e) for e in (fx, fu, yx, yu, f)])
    z0 = dae.consistent_z(x0, c, t, t, np.zeros(dae.nz)) if dae.nz else np.zeros(0)
    A, B, Cm, D, f0 = (np.array(v) for v in F(x0, z0, c, t, t))
    return StateSpace(A, B.reshape(dae.nx, len(iu)), Cm.reshape(len(outputs), dae.nx),
                      D.reshape(len(outputs), len(iu)), list(dae.state_names), inputs, outputs,
                      x0, c[iu] if iu else np.zeros(0), f0.ravel(), m.describe(dae.combo))
