"""gearlib.linear: mass, damping and stiffness matrices from the energy declarations, and the
state-space linearisation, against matrices derived by hand for small models."""
import numpy as np
import pytest

import gearlib
from gearlib import Model, Parameter
from gearlib.components.blocks import Constant
from gearlib.components.electrical import ConstantVoltage, DCMotor, Ground
from gearlib.components.friction import FORWARD, FREE, STUCK, Clutch
from gearlib.components.rotational import (ConstantTorque, Damper, Fixed, IdealGear, Inertia,
                                           PartialCompliant, SpringDamper)
from gearlib.linear import LinearisationError, mechanical_matrices, state_space
from gearlib.steady import steady_state

J1, J2, N, C, D = 0.3, 1.7, 2.5, 4.0e3, 1.5   # kg.m2, kg.m2, -, N.m/rad, N.m.s/rad


def geared_pair(T=0.0):
    """J1 -- gear (phi_J1 = N phi_b) -- spring-damper (c, d) -- J2; torque T on J1.

    Twist phi_rel = phi_J2 - phi_J1/N, so V = c (phi_2 - phi_1/N)^2/2, P = d (w_2 - w_1/N)^2."""
    m = Model("pair")
    m.src = ConstantTorque(tau_constant=T)
    m.J1 = Inertia(J=J1)
    m.gear = IdealGear(ratio=N)
    m.shaft = SpringDamper(c=C, d=D)
    m.J2 = Inertia(J=J2)
    for a, b in [(m.src.flange, m.J1.flange_a), (m.J1.flange_b, m.gear.flange_a),
                 (m.gear.flange_b, m.shaft.flange_a), (m.shaft.flange_b, m.J2.flange_a)]:
        m.connect(a, b)
    return m


def clutched_pair():
    """J1 -- clutch -- J2 -- spring-damper (c, d) -- fixed frame."""
    m = Model("clutched")
    m.J1 = Inertia(J=J1)
    m.clutch = Clutch(mu_k=0.3, cgeo=0.1, fn_max=100.0)
    m.J2 = Inertia(J=J2)
    m.shaft = SpringDamper(c=C, d=D)
    m.fix = Fixed()
    m.f = Constant(k=1.0)
    for a, b in [(m.J1.flange_b, m.clutch.flange_a), (m.clutch.flange_b, m.J2.flange_a),
                 (m.J2.flange_b, m.shaft.flange_a), (m.shaft.flange_b, m.fix.flange)]:
        m.connect(a, b)
    m.connect(m.f.y, m.clutch.f_normalized)
    return m


def test_geared_pair_in_the_inertia_angles():
    mm = mechanical_matrices(geared_pair(), {}, ["J1.phi", "J2.phi"])
    pattern = np.array([[1 / N ** 2, -1 / N], [-1 / N, 1.0]])
    np.testing.assert_allclose(mm.M, np.diag([J1, J2]), rtol=1e-14, atol=0)
    np.testing.assert_allclose(mm.K, C * pattern, rtol=1e-14, atol=0)
    np.testing.assert_allclose(mm.C, D * pattern, rtol=1e-14, atol=0)
    assert mm.nonlinear_dissipation == []
    # free-free pair with the reflected inertia N^2 J1: w^2 = c (N^2 J1 + J2) / (N^2 J1 J2)
    w = np.sqrt(C * (N ** 2 * J1 + J2) / (N ** 2 * J1 * J2))
    np.testing.assert_allclose(mm.natural_frequencies(), [0.0, w / (2 * np.pi)], rtol=1e-12,
                               atol=1e-9)


def test_geared_pair_on_the_gear_output_side():
    """phi_b = phi_J1 / N: the pinion inertia reflects as N^2 J1."""
    mm = mechanical_matrices(geared_pair(), {}, ["gear.flange_b.phi", "J2.phi"])
    np.testing.assert_allclose(mm.M, np.diag([N ** 2 * J1, J2]), rtol=1e-14)
    np.testing.assert_allclose(mm.K, C * np.array([[1, -1], [-1, 1.0]]), rtol=1e-14)


def test_geared_pair_in_a_relative_coordinate():
    """q = [phi_1, phi_rel], phi_2 = phi_rel + phi_1/N:
    T = J1 w1^2/2 + J2 (w_rel + w1/N)^2/2 -> M = [[J1 + J2/N^2, J2/N], [J2/N, J2]]."""
    mm = mechanical_matrices(geared_pair(), {}, ["J1.phi", "shaft.phi_rel"])
    np.testing.assert_allclose(mm.M, [[J1 + J2 / N ** 2, J2 / N], [J2 / N, J2]], rtol=1e-14)
    np.testing.assert_allclose(mm.K, np.diag([0.0, C]), rtol=1e-14, atol=1e-12)
    np.testing.assert_allclose(mm.C, np.diag([0.0, D]), rtol=1e-14, atol=1e-15)


def test_state_space_matches_the_second_order_form():
    """In the mode's own positions p (q = A p): p'' = -Mp^-1 (Kp p + Cp p') + Mp^-1 A^T F,
    Mp = A^T M A etc.; the torque T on J1 is the input."""
    m = geared_pair(T=2.0)
    sim = gearlib.Simulator(m)
    mm = mechanical_matrices(sim, {}, ["J1.phi", "J2.phi"])
    ss = state_space(sim, {}, inputs=["src.tau_constant"], outputs=["shaft.tau"])
    ip = [ss.states.index(n) for n in mm.positions]
    iv = [ss.states.index(n) for n in mm.speeds]
    A = mm.A
    Mp, Kp, Cp = (A.T @ X @ A for X in (mm.M, mm.K, mm.C))
    np.testing.assert_allclose(ss.A[np.ix_(ip, iv)], np.eye(2), atol=0)
    np.testing.assert_allclose(ss.A[np.ix_(ip, ip)], 0.0, atol=0)
    np.testing.assert_allclose(ss.A[np.ix_(iv, ip)], -np.linalg.solve(Mp, Kp), rtol=1e-12)
    np.testing.assert_allclose(ss.A[np.ix_(iv, iv)], -np.linalg.solve(Mp, Cp), rtol=1e-12)
    np.testing.assert_allclose(ss.B[iv, 0], np.linalg.solve(Mp, A.T @ [1.0, 0.0]), rtol=1e-12)
    # shaft torque c phi_rel + d w_rel, phi_rel = phi_2 - phi_1/N in q
    Cq = np.zeros(4)
    Cq[ip] = C * np.array([-1 / N, 1.0]) @ A
    Cq[iv] = D * np.array([-1 / N, 1.0]) @ A
    np.testing.assert_allclose(ss.C[0], Cq, rtol=1e-12)
    assert ss.D.shape == (1, 1) and ss.D[0, 0] == 0.0


def test_stuck_clutch_merges_the_inertias():
    mm = mechanical_matrices(clutched_pair(), {"clutch": STUCK}, ["J1.phi"])
    np.testing.assert_allclose(mm.M, [[J1 + J2]], rtol=1e-14)
    np.testing.assert_allclose(mm.K, [[C]], rtol=1e-14)
    np.testing.assert_allclose(mm.C, [[D]], rtol=1e-14)
    assert mm.nonlinear_dissipation == []      # a stuck clutch does not slip, so no loss
    np.testing.assert_allclose(mm.natural_frequencies(), [np.sqrt(C / (J1 + J2)) / (2 * np.pi)],
                               rtol=1e-12)
    # the other side of the clutch describes the same merged body
    mm2 = mechanical_matrices(clutched_pair(), {"clutch": STUCK}, ["J2.phi"])
    np.testing.assert_allclose(mm2.M, mm.M, rtol=1e-14)


def test_sliding_clutch_keeps_two_bodies_and_is_not_viscous():
    mm = mechanical_matrices(clutched_pair(), {"clutch": FORWARD}, ["J1.phi", "J2.phi"])
    np.testing.assert_allclose(mm.M, np.diag([J1, J2]), rtol=1e-14)
    np.testing.assert_allclose(mm.K, np.diag([0.0, C]), rtol=1e-14, atol=0)
    np.testing.assert_allclose(mm.C, np.diag([0.0, D]), rtol=1e-14, atol=0)
    assert mm.nonlinear_dissipation == ["Clutch 'clutch'"]
    free = mechanical_matrices(clutched_pair(), {"clutch": FREE}, ["J1.phi", "J2.phi"])
    assert free.nonlinear_dissipation == []    # no torque, no dissipation
    np.testing.assert_allclose(free.M, mm.M, rtol=1e-14)


@pytest.mark.parametrize("mode, q, message", [
    ({"clutch": STUCK}, ["J1.phi", "J2.phi"], "2 coordinates for 1 position states"),
    ({"clutch": FORWARD}, ["J1.phi"], "1 coordinates for 2 position states"),
    ({"clutch": FORWARD}, ["J1.phi", "J1.flange_b.phi"], "dependent"),
    ({"clutch": FORWARD}, ["J1.w", "J2.phi"], "non-position states"),
    ({"clutch": STUCK}, ["J1.phi_x"], "did you mean J1.phi"),
    ({"klutch": STUCK}, ["J1.phi"], r"mode: .klutch. is not an element with modes"),
])
def test_clear_errors(mode, q, message):
    with pytest.raises(LinearisationError, match=message):
        mechanical_matrices(clutched_pair(), mode, q)


class CubicSpring(PartialCompliant):
    """tau = k phi_rel^3, V = k phi_rel^4 / 4 (tangent stiffness 3 k phi_rel^2)."""

    k = Parameter(description="cubic stiffness", unit="N.m/rad3")

    def equations(self):
        return super().equations() + [self.tau == self.k * self.phi_rel ** 3]

    def stored_energy(self):
        return 0.25 * self.k * self.phi_rel ** 4


def test_nonquadratic_energy_needs_an_operating_point():
    m = Model("cubic")
    m.J = Inertia(J=J1)
    m.s = CubicSpring(k=50.0)
    m.fix = Fixed()
    m.connect(m.J.flange_b, m.s.flange_a)
    m.connect(m.s.flange_b, m.fix.flange)
    with pytest.raises(LinearisationError, match="operating point"):
        mechanical_matrices(m, {}, ["J.phi"])
    mm = mechanical_matrices(m, {}, ["J.phi"], at={"J.phi": 0.2})
    np.testing.assert_allclose(mm.K, [[3 * 50.0 * 0.2 ** 2]], rtol=1e-13)
    np.testing.assert_allclose(mm.M, [[J1]], rtol=1e-14)


def test_dc_motor_state_space_at_its_steady_state():
    """L di/dt = V - R i - k w, J dw/dt = k i - d w: A and B by hand; the inductor's magnetic
    energy and the resistor loss are not mechanical, the damper is."""
    R, L, k, J, d, V = 2.0, 0.01, 0.5, 0.02, 0.003, 24.0
    m = Model("dc")
    m.gnd = Ground()
    m.src = ConstantVoltage(V=V)
    m.motor = DCMotor(R=R, L=L, k_emf=k, J=J)
    m.damp = Damper(d=d)
    m.fix = Fixed()
    m.connect(m.src.p, m.motor.p)
    m.connect(m.motor.n, m.src.n)
    m.connect(m.src.n, m.gnd.p)
    m.connect(m.motor.flange, m.damp.flange_a)
    m.connect(m.damp.flange_b, m.fix.flange)
    sim = gearlib.Simulator(m)
    ss0 = steady_state(sim, {}, 0.0)
    w_ss = V * k / (R * d + k ** 2)
    assert ss0["motor.rotor.w"] == pytest.approx(w_ss, rel=1e-10)
    ss = state_space(sim, {}, at=ss0, inputs=["src.V"], outputs=["motor.rotor.w"])
    iw, ii = ss.states.index("motor.rotor.w"), ss.states.index("motor.inductor.i")
    sub = ss.A[np.ix_([iw, ii], [iw, ii])]
    np.testing.assert_allclose(sub, [[-d / J, k / J], [-k / L, -R / L]], rtol=1e-12)
    np.testing.assert_allclose(ss.B[[iw, ii], 0], [0.0, 1.0 / L], rtol=1e-12, atol=0)
    assert ss.C[0, iw] == 1.0 and np.count_nonzero(ss.C) == 1
    np.testing.assert_allclose(ss.xdot0[[iw, ii]], 0.0, atol=1e-9)   # an equilibrium
    mm = mechanical_matrices(sim, {}, ["motor.rotor.phi"])
    np.testing.assert_allclose(mm.M, [[J]], rtol=1e-14)
    np.testing.assert_allclose(mm.C, [[d]], rtol=1e-14)
    np.testing.assert_allclose(mm.K, [[0.0]], atol=0)
    assert any("inductor" in s for s in mm.non_mechanical)
    assert any("resistor" in s for s in mm.non_mechanical)
