"""Energy and angular-momentum balances of components on moving supports (``use_support=True``).

Every model here has a *free housing*: an :class:`Inertia` ``H`` that is not grounded and that
only the components' reaction torques act on. The balances then test the support reactions and
the power declarations, which a grounded support hides (a grounded support absorbs any torque
and does no work):

- **Angular momentum.** All axes are parallel (1-D rotation), the model's speeds ``w_i =
  der(phi_i)`` are absolute (inertial frame) and every coupling element (gear, brake, load, EMF,
  torque source, spring, damper) is massless. A massless element exerts zero net torque on the
  bodies, ``sum_ports tau_port = 0``, so with nothing grounded

      L = sum_i J_i w_i = const,

  and with a torque ``tau_ext`` reacting on the ground, ``dL/dt = tau_ext``. For a gear in a
  moving housing the ratio enters only the split of the internal torques (``flange_b.tau =
  -ratio flange_a.tau``, ``support.tau = (ratio - 1) flange_a.tau``), never the weights of
  ``L``: each wheel's spin momentum is ``J w`` with its *absolute* speed (its orbital momentum
  about the housing axis belongs to the housing inertia), not ``J`` reflected through the ratio,
  which is the grounded-housing equivalent inertia.

- **Energy.** ``E_stored(t) - E_stored(0) = E_supplied(t) - E_dissipated(t)``: kinetic
  ``J w^2 / 2`` (absolute speeds), spring and inductor energies, against the sources'
  ``supplied_power`` and the losses' ``dissipated_power`` (components' own declarations),
  integrated by the simulator's energy audit (``energy=True``: two extra IDAS states). A
  component between a flange and a moving support exchanges power ``tau (w_flange - w_support)``,
  so a declaration that uses the absolute speed, or a reaction with the wrong sign (which makes
  the element exert a net torque and so do net work ``~ tau w_support``), leaves a residual.

Tolerances: IDAS with local relative tolerance ``RTOL = 1e-10``. The momentum is a linear
function of the states and the energy integrals are states, so what is left of either balance is
the global integration error: a multiple of ``RTOL`` times the scale of the quantity, growing
with the number of steps and oscillations of the run (it scales with ``RTOL``; for the
oscillating gear models it is the largest, a few hundred ``RTOL``). The bounds are ``MARGIN
RTOL = 1e-6`` of the scale (the momentum carried, ``sum J_i max|w_i|``, or the energy
throughput, ``max|E_stored| + max|E_supplied| + max E_dissipated``), the bound of the
friction energy audit in test_friction.py: well above that integration error, and far below what
a misrouted reaction or a wrong power declaration produces, a sizeable fraction of the momentum
or energy exchanged with the housing. Each test also checks that the housing exchanges a
sizeable share (so that a balance is not satisfied trivially by a housing that neither moves
nor takes torque).

A gear whose support and both flanges are states (inertias on all three) ties three states in
one rigid relation, ``phi_a - phi_s = ratio (phi_b - phi_s)``; the reduction eliminates one of
them as a combination of the other two.
"""
import math

import numpy as np
import pytest

import gearlib
from gearlib import Model
from gearlib.components.blocks import Constant, Sine
from gearlib.components.electrical import ConstantVoltage, DCMotor, Ground
from gearlib.components.friction import BACKWARD, FORWARD, STUCK, Brake
from gearlib.components.loads import EddyCurrentBrake, TanhDynamometer
from gearlib.components.rotational import IdealGear, Inertia, SpringDamper, Torque

RTOL, ATOL = 1e-10, 1e-12
MARGIN = 1e4       # bound = MARGIN * RTOL * scale (see module docstring)
DT = 1e-3          # s, output grid


def run(model, t_end):
    sim = gearlib.Simulator(model, rtol=RTOL, atol=ATOL, energy=True, dt=DT)
    res = sim.run(t_end)
    assert res.complete, res.message
    return res


def sine_impulse(amplitude, f, offset, t):
    """int_0^t (offset + amplitude sin(2 pi f s)) ds [N.m.s]."""
    return offset * t + amplitude / (2 * math.pi * f) * (1 - np.cos(2 * math.pi * f * t))


def check_momentum(res, bodies, impulse=0.0, housing="H", exchanged=0.1):
    """``L(t) - L(0) = impulse(t)`` with ``L = sum J_i w_i`` over ``bodies`` ({name: J}).

    Returns the largest imbalance relative to the momentum scale ``sum J_i max|w_i|``."""
    L = sum(J * res[f"{n}.w"] for n, J in bodies.items())
    scale = sum(J * np.max(np.abs(res[f"{n}.w"])) for n, J in bodies.items())
    err = np.max(np.abs(L - L[0] - impulse)) / scale
    assert err <= MARGIN * RTOL, (f"angular momentum imbalance {err:.3e} of the scale "
                                  f"{scale:.4g} N.m.s (bound {MARGIN * RTOL:.0e})")
    # not trivial: the housing's own momentum changes by a sizeable share of the scale
    LH = bodies[housing] * res[f"{housing}.w"]
    assert np.ptp(LH) > exchanged * scale
    return err


def check_energy(res, supports, housing="H", share=0.02):
    """``E_stored(t) - E_stored(0) = E_supplied(t) - E_dissipated(t)`` for all t.

    Not trivial: through at least one of the flanges ``supports`` on the housing the work
    ``int |tau w_H| dt`` is ``share`` of the throughput (default 2 %, 2e4 times the bound). That
    is the size of what a power declaration with the absolute instead of the relative speed, or
    a reaction of the wrong sign, would leave in the balance (a trapezoid on the output grid:
    only a size, not part of the balance). Returns the largest residual relative to the
    throughput."""
    E, S, D = res["energy.stored"], res["energy.supplied"], res["energy.dissipated"]
    scale = np.max(np.abs(E)) + np.max(np.abs(S)) + np.max(np.abs(D))
    err = np.max(np.abs((E - E[0]) - (S - D))) / scale
    assert err <= MARGIN * RTOL, (f"energy residual {err:.3e} of the throughput {scale:.4g} J "
                                  f"(bound {MARGIN * RTOL:.0e})")
    assert np.all(np.diff(D) >= -MARGIN * RTOL * scale)  # losses only dissipate
    w_H = res[f"{housing}.w"]
    support_work = max(np.trapezoid(np.abs(res[f"{k}.tau"] * w_H), res.time) for k in supports)
    assert support_work > share * scale
    return err


# ---- ideal gear on a free housing ------------------------------------------------------------
J_H, J_A = 0.4, 0.05                   # kg.m2: housing, body on the gear's other flange
TQ = dict(amplitude=3.0, f=2.0, offset=1.0)  # N.m, Hz, N.m: the driving torque signal


def gear_on_free_housing(ratio, driven, grounded=False):
    """Housing ``H`` (free inertia, w0 = -4 rad/s) carries the gear's support; a body ``A`` on one
    gear flange, tied to the housing by a spring-damper (a compliant shaft mount); a torque
    source drives the other (massless) gear flange and reacts on the housing, or on the ground
    with ``grounded``. ``driven``: the gear flange the source drives ("a" or "b")."""
    m = Model("gear_housing")
    m.H = Inertia(J=J_H, phi0=0.0, w0=-4.0)
    m.A = Inertia(J=J_A, phi0=0.3, w0=25.0)
    m.gear = IdealGear(ratio=ratio, use_support=True)
    m.mount = SpringDamper(c=40.0, d=0.05)
    m.src = Torque(use_support=not grounded)
    m.sig = Sine(**TQ)
    body_side, src_side = ((m.gear.flange_a, m.gear.flange_b) if driven == "b"
                           else (m.gear.flange_b, m.gear.flange_a))
    m.connect(m.gear.support, m.H.flange_a)
    m.connect(m.A.flange_b, body_side)
    m.connect(m.src.flange, src_side)
    m.connect(m.sig.y, m.src.tau)
    m.connect(m.A.flange_a, m.mount.flange_a)
    m.connect(m.mount.flange_b, m.H.flange_b)
    if not grounded:
        m.connect(m.src.support, m.H.flange_b)
    return m


GEARS = [(3.0, "b"), (3.0, "a"), (-2.5, "b"), (-2.5, "a")]
GEAR_IDS = ["ratio3-drive_b", "ratio3-drive_a", "ratio-2.5-drive_b", "ratio-2.5-drive_a"]


def test_gear_between_two_inertias_in_a_free_housing():
    """The textbook case: inertias on both gear flanges, the support on the free housing, the
    output shaft tied to the housing by a spring-damper. ``J_A w_A + J_B w_B + J_H w_H = const``
    and the energy audit closes; the three speeds keep the gear's relation."""
    m = Model("gear_two_inertias")
    m.H = Inertia(J=J_H, phi0=0.0, w0=-4.0)
    m.A = Inertia(J=J_A, phi0=0.3, w0=25.0)
    m.B = Inertia(J=0.2)
    m.gear = IdealGear(ratio=3.0, use_support=True)
    m.mount = SpringDamper(c=40.0, d=0.05)
    m.connect(m.A.flange_b, m.gear.flange_a)
    m.connect(m.gear.flange_b, m.B.flange_a)
    m.connect(m.gear.support, m.H.flange_a)
    m.connect(m.B.flange_b, m.mount.flange_a)
    m.connect(m.mount.flange_b, m.H.flange_b)
    res = run(m, 2.0)
    check_momentum(res, {"H": J_H, "A": J_A, "B": 0.2})
    check_energy(res, ["gear.support"])
    wA, wB, wH = res["A.w"], res["B.w"], res["H.w"]
    np.testing.assert_allclose(wA - wH, 3.0 * (wB - wH), rtol=0, atol=1e-12 * np.max(np.abs(wA)))


@pytest.mark.parametrize("ratio, driven", GEARS, ids=GEAR_IDS)
def test_gear_on_free_housing_conserves_angular_momentum(ratio, driven):
    """Nothing grounded: ``J_H w_H + J_A w_A = const`` (the gear, source and mount are massless;
    the gear's support reaction ``-(flange_a.tau + flange_b.tau)`` closes its torque sum).

    The reaction itself, from the torque balance of the massless driven flange (the source's
    ``tau`` enters the gear there): driven at flange_b, ``flange_b.tau = tau``, ``flange_a.tau =
    -tau / ratio`` and the housing takes ``support.tau = -(1 - 1/ratio) tau``; driven at flange_a,
    ``support.tau = -(1 - ratio) tau``. Algebraic in each sample: bound 1e-12 of max|tau|."""
    res = run(gear_on_free_housing(ratio, driven), 2.0)
    check_momentum(res, {"H": J_H, "A": J_A})
    tau = res["src.tau"]
    share = (1 - 1 / ratio) if driven == "b" else (1 - ratio)
    np.testing.assert_allclose(res["gear.support.tau"], -share * tau, rtol=0,
                               atol=1e-12 * np.max(np.abs(tau)))


@pytest.mark.parametrize("ratio, driven", GEARS, ids=GEAR_IDS)
def test_gear_on_free_housing_energy_balance(ratio, driven):
    """``dE/dt = tau (w_src_flange - w_H) - d w_mount^2``: the ideal gear on the moving housing
    neither stores nor dissipates (``sum_ports tau w = 0`` with the relative kinematics), the
    source supplies ``tau`` times its speed relative to its support."""
    res = run(gear_on_free_housing(ratio, driven), 2.0)
    check_energy(res, ["gear.support", "src.support"])


@pytest.mark.parametrize("ratio, driven", GEARS[:2], ids=GEAR_IDS[:2])
def test_gear_on_free_housing_with_a_grounded_torque(ratio, driven):
    """The source reacts on the ground: ``dL/dt = tau(t)``, so ``L(t) - L(0) = int tau dt``
    (closed form of the sine), whatever the gear ratio; the energy audit closes with the
    source's absolute-speed power."""
    res = run(gear_on_free_housing(ratio, driven, grounded=True), 2.0)
    check_momentum(res, {"H": J_H, "A": J_A}, impulse=sine_impulse(t=res.time, **TQ))
    check_energy(res, ["gear.support"])


# ---- torque source on a support --------------------------------------------------------------
def torque_on_free_housing(grounded=False):
    """Torque source between a rotor ``R`` and the free housing ``H`` (its support), the two tied
    by a spring-damper; ``grounded``: the source reacts on the ground instead."""
    m = Model("torque_housing")
    m.H = Inertia(J=0.5, phi0=0.0, w0=3.0)
    m.R = Inertia(J=0.1, phi0=0.2, w0=-6.0)
    m.src = Torque(use_support=not grounded)
    m.sig = Sine(amplitude=5.0, f=1.0, offset=1.0)
    m.shaft = SpringDamper(c=30.0, d=0.1)
    m.connect(m.sig.y, m.src.tau)
    m.connect(m.src.flange, m.R.flange_a)
    m.connect(m.R.flange_b, m.shaft.flange_a)
    m.connect(m.shaft.flange_b, m.H.flange_a)
    if not grounded:
        m.connect(m.src.support, m.H.flange_b)
    return m


@pytest.mark.parametrize("grounded", [False, True], ids=["on_housing", "grounded"])
def test_torque_source_balances(grounded):
    """On the housing: ``J_R w_R + J_H w_H = const`` and the source supplies ``tau (w_R - w_H)``;
    grounded: ``dL/dt = tau`` and it supplies ``tau w_R``."""
    res = run(torque_on_free_housing(grounded), 2.0)
    impulse = sine_impulse(5.0, 1.0, 1.0, res.time) if grounded else 0.0
    check_momentum(res, {"H": 0.5, "R": 0.1}, impulse=impulse)
    check_energy(res, ["shaft.flange_b"] if grounded else ["src.support"])


# ---- brake on a free housing -----------------------------------------------------------------
def brake_on_free_housing():
    """Rotor ``R`` braked against the free housing ``H`` (kinetic torque mu_k cgeo fn = 4 N.m,
    breakaway 4.8 N.m); a torque source between them (on the housing) makes it stick and slip."""
    m = Model("brake_housing")
    m.H = Inertia(J=0.8, phi0=0.0, w0=-5.0)
    m.R = Inertia(J=0.2, phi0=0.0, w0=15.0)
    m.brake = Brake(mu_k=0.4, cgeo=0.1, fn_max=100.0, peak=1.2, use_support=True)
    m.f = Constant(k=1.0)
    m.src = Torque(use_support=True)
    m.sig = Sine(amplitude=8.0, f=1.0)
    m.connect(m.f.y, m.brake.f_normalized)
    m.connect(m.sig.y, m.src.tau)
    m.connect(m.R.flange_b, m.brake.flange_a)
    m.connect(m.brake.support, m.H.flange_a)
    m.connect(m.src.flange, m.R.flange_a)
    m.connect(m.src.support, m.H.flange_b)
    return m


@pytest.fixture(scope="module")
def brake_run():
    return run(brake_on_free_housing(), 3.0)


def test_brake_on_free_housing_conserves_angular_momentum(brake_run):
    """``J_R w_R + J_H w_H = const`` through slipping, lock-up and breakaway: the brake's torque
    on the rotor (``flange_a.tau + flange_b.tau = tau``) and on the housing (``support.tau =
    -tau``) cancel, in every mode."""
    res = brake_run
    check_momentum(res, {"H": 0.8, "R": 0.2})
    switches = [(e.from_mode, e.to_mode) for e in res.events]
    assert any(b == STUCK for _, b in switches)            # it locks the rotor to the housing
    assert any(a == STUCK for a, _ in switches)            # and breaks away again
    assert any(b in (FORWARD, BACKWARD) and a != STUCK for a, b in switches)  # slip reversal


def test_brake_on_free_housing_energy_balance(brake_run):
    """``dE/dt = tau_src (w_R - w_H) - tau w_rel`` with the slip ``w_rel = w_R - w_H`` relative to
    the moving support (the brake's ``dissipated_power``), through all the mode switches."""
    res = brake_run
    check_energy(res, ["brake.support"])


# ---- dynamometer loads on a free housing -----------------------------------------------------
LOADS = {"tanh": lambda: TanhDynamometer(T_set=3.0, V_d=0.5, use_support=True),
         "eddy": lambda: EddyCurrentBrake(tau_nom=3.0, w_nom=10.0, use_support=True)}


def load_on_free_housing(load):
    """A dyno (floating test stand ``H``, free, w0 = -8 rad/s) brakes a rotor ``R`` that a torque
    source mounted on the same stand drives: all torques are internal to rotor + stand."""
    m = Model("dyno_housing")
    m.H = Inertia(J=0.6, phi0=0.0, w0=-8.0)
    m.R = Inertia(J=0.15, phi0=0.0, w0=30.0)
    m.load = load
    m.src = Torque(use_support=True)
    m.sig = Sine(amplitude=2.0, f=1.5, offset=1.5)
    m.connect(m.sig.y, m.src.tau)
    m.connect(m.src.flange, m.R.flange_a)
    m.connect(m.R.flange_b, m.load.flange)
    m.connect(m.load.support, m.H.flange_a)
    m.connect(m.src.support, m.H.flange_b)
    return m


@pytest.mark.parametrize("kind", sorted(LOADS))
def test_load_on_free_housing_balances(kind):
    """``J_R w_R + J_H w_H = const``; ``dE/dt = tau_src (w_R - w_H) - tau w`` with the load's
    speed ``w = w_R - w_H`` relative to its support (``dissipated_power = tau w >= 0``). The stand
    keeps moving (its speed stays well away from zero), so an absolute-speed loss ``tau w_R``
    would differ from ``tau w`` by ``tau w_H``."""
    res = run(load_on_free_housing(LOADS[kind]()), 2.0)
    check_momentum(res, {"H": 0.6, "R": 0.15}, exchanged=0.02)
    check_energy(res, ["load.support"])
    assert np.all(res["load.tau"] * res["load.w"] >= 0)
    assert np.min(np.abs(res["H.w"])) > 2.0
    np.testing.assert_allclose(res["load.w"], res["R.w"] - res["H.w"], rtol=0,
                               atol=MARGIN * RTOL * np.max(np.abs(res["R.w"])))


# ---- DC motor with its stator on a free housing ----------------------------------------------
K_EMF = 0.5                             # V.s/rad
J_ROT, J_B, J_STATOR = 0.01, 0.05, 0.1  # kg.m2


def motor_on_free_housing(k_t):
    """DCMotor (R = 1 Ohm, L = 0.05 H) fed by 12 V, its stator on the free housing ``H``
    (w0 = 5 rad/s), driving a load inertia ``B`` through a compliant shaft."""
    m = Model("motor_housing")
    m.src = ConstantVoltage(V=12.0)
    m.gnd = Ground()
    m.motor = DCMotor(R=1.0, L=0.05, k_emf=K_EMF, k_t=k_t, J=J_ROT, i0=0.0, w0=0.0, phi0=0.0,
                      use_support=True)
    m.H = Inertia(J=J_STATOR, phi0=0.0, w0=5.0)
    m.B = Inertia(J=J_B, phi0=0.0, w0=0.0)
    m.shaft = SpringDamper(c=20.0, d=0.02)
    m.connect(m.src.p, m.motor.p)
    m.connect(m.motor.n, m.src.n)
    m.connect(m.src.n, m.gnd.p)
    m.connect(m.motor.support, m.H.flange_a)
    m.connect(m.motor.flange, m.shaft.flange_a)
    m.connect(m.shaft.flange_b, m.B.flange_a)
    return m


@pytest.mark.parametrize("k_t", [K_EMF, 0.35], ids=["k_t=k_emf", "k_t<k_emf"])
def test_motor_on_free_housing_balances(k_t):
    """Mechanical: ``J_rot w_rot + J_B w_B + J_H w_H = const`` (the stator takes ``support.tau =
    k_t i``, the rotor ``-k_t i``). Energy: ``d/dt(sum J w^2/2 + c phi^2/2 + L i^2/2) = -V i_src
    - R i^2 - d w_shaft^2 + (k_t - k_emf) i w`` (MSL signs: the source current ``i_src`` is
    negative when it delivers) with the rotor speed ``w`` relative to the stator."""
    res = run(motor_on_free_housing(k_t), 1.0)
    check_momentum(res, {"H": J_STATOR, "motor.rotor": J_ROT, "B": J_B})
    check_energy(res, ["motor.emf.support"])


@pytest.mark.parametrize("k_t", [K_EMF, 0.35], ids=["k_t=k_emf", "k_t<k_emf"])
def test_motor_on_free_housing_electrical_power(k_t):
    """At every sample: electrical power in = resistive loss + magnetic power + EMF input,
    ``-v_src i_src = R i^2 + v_L i + v_emf i``, and the EMF's mechanical output into the bodies,
    from its cut torques and the *absolute* speeds of rotor and stator, ``P_mech =
    -(flange.tau w_rot + support.tau w_H)``, equals its electrical input plus its declared
    supplied power: ``P_mech = v_emf i + (k_t - k_emf) i w`` with ``w = w_rot - w_H``. These
    are algebraic identities of each sample (no quadrature): bound 1e-12 of the power scale
    (round-off of a few operations on values of that size, with a wide margin)."""
    res = run(motor_on_free_housing(k_t), 1.0)
    i = res["motor.emf.i"]
    p_in = -res["src.v"] * res["src.i"]
    p_R = res["motor.resistor.v"] * res["motor.resistor.i"]
    p_L = res["motor.inductor.v"] * res["motor.inductor.i"]
    p_el = res["motor.emf.v"] * i
    p_mech = -(res["motor.emf.flange.tau"] * res["motor.rotor.w"]
               + res["motor.emf.support.tau"] * res["H.w"])
    w_rel = res["motor.rotor.w"] - res["H.w"]
    scale = np.max(np.abs(p_in))
    assert scale > 10.0                                       # W
    assert np.max(np.abs(p_in - p_R - p_L - p_el)) <= 1e-12 * scale
    assert np.max(np.abs(p_mech - p_el - (k_t - K_EMF) * i * w_rel)) <= 1e-12 * scale
    # the stator moves and takes the reaction: its share of the power is not negligible
    assert np.max(np.abs(res["motor.emf.support.tau"] * res["H.w"])) > 0.05 * scale
