"""Synthetic drivetrains for the scaling benchmark.

``drivetrain(n)``: a flexible shaft line of fixed total inertia ``J_TOTAL`` and fixed
segment-to-segment compliance, discretised into ``n`` inertias (``J_TOTAL / n`` each). Every joint
is a spring-damper (stiffness ``C0 n``, proportional damping ``d = XI c``) except ``n_clutches``
(default 4) evenly spaced ones (every ``n/5``-th joint), which are Stribeck clutches whose normal
force steps on and, later, off again: while pressed they slip, then lock (and may break away
again under the sine drive); when released they open. A sine torque drives the first inertia
and a viscous damper to the housing loads the last one; the clutch-separated sections start at
different speeds.

Because the discretisation refines one physical system, the clutch dynamics (what slips and
locks when) are nearly the same for every ``n`` and the growth of the build and simulation
times with ``n`` is the software's. What does grow is the highest natural frequency of the
chain (about ``2 n sqrt(C0 / J_TOTAL)``), but the proportional damping makes those modes
overdamped (stiff, not oscillatory), which an implicit integrator steps over.

Everything is built from library components, so it exercises the same flattener, alias
elimination, per-mode reduction and event loop as the Chariot.
"""
from __future__ import annotations

from gearlib import Model
from gearlib.components.blocks import Add, Sine, Step
from gearlib.components.friction import Clutch
from gearlib.components.rotational import Damper, Fixed, Inertia, SpringDamper, Torque

J_TOTAL = 0.1                       # kg.m2, whole shaft line
C0 = 1.0e3                          # N.m/rad: segment stiffness C0 * n
XI = 1.0e-3                         # s: proportional damping d = XI * c
T_END = 1.0                         # s


def clutch_joints(n, n_clutches=4):
    """Indices (1-based joint k joins inertia k and k+1) of the clutch joints."""
    if n < 2:
        raise ValueError("a drivetrain needs at least 2 inertias")
    k = max(1, min(n_clutches, n - 1))
    step = n / (k + 1)
    joints = sorted({min(n - 1, max(1, round(step * (i + 1)))) for i in range(k)})
    return joints


def drivetrain(n, n_clutches=4, t_end=T_END):
    """The ``n``-inertia chain described in the module docstring."""
    m = Model(f"chain{n}")
    joints = set(clutch_joints(n, n_clutches))
    m.fixed = Fixed()
    m.drive = Sine(amplitude=5.0, f=3.0, offset=2.0)
    m.torque = Torque(use_support=True)
    m.connect(m.drive.y, m.torque.tau)
    m.connect(m.torque.support, m.fixed.flange)
    inertias = []
    segment = 0
    for i in range(1, n + 1):
        # each clutch-separated segment starts at its own speed (the first one fastest)
        w0 = 20.0 - 5.0 * segment
        inertias.append(m.add(f"J{i}", Inertia(J=J_TOTAL / n, phi0=0.0, w0=w0)))
        if i in joints:
            segment += 1
    m.connect(m.torque.flange, inertias[0].flange_a)
    for i in range(1, n):
        a, b = inertias[i - 1], inertias[i]
        if i in joints:
            q = sorted(joints).index(i)
            cl = m.add(f"clutch{q + 1}", Clutch(mu_k=0.3, mu_s=0.4, w_stb=0.5, cgeo=0.05,
                                                fn_max=400.0, peak=1.1))
            on = 0.05 + 0.1 * q * t_end
            off = on + 0.5 * t_end
            s_on = m.add(f"on{q + 1}", Step(start_time=on))
            s_off = m.add(f"off{q + 1}", Step(height=-1.0, start_time=off))
            add = m.add(f"fn{q + 1}", Add())
            m.connect(s_on.y, add.u1)
            m.connect(s_off.y, add.u2)
            m.connect(add.y, cl.f_normalized)
            m.connect(a.flange_b, cl.flange_a)
            m.connect(cl.flange_b, b.flange_a)
        else:
            sd = m.add(f"shaft{i}", SpringDamper(c=C0 * n, d=XI * C0 * n))
            m.connect(a.flange_b, sd.flange_a)
            m.connect(sd.flange_b, b.flange_a)
    m.load = Damper(d=0.05)
    m.connect(inertias[-1].flange_b, m.load.flange_a)
    m.connect(m.load.flange_b, m.fixed.flange)
    return m
