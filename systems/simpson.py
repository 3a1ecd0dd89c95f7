"""A three-speed Simpson planetary automatic transmission driving a vehicle.

Two planetary sets on one sun shaft (Simpson, 1950s; the Chrysler TorqueFlite and GM
Turbo-Hydramatic 400 used it). Shift elements:

- ``c1`` forward clutch: input shaft -> front ring (applied in every forward gear);
- ``c2`` high clutch: input shaft -> sun shaft (third gear);
- ``b1`` intermediate band brake: sun shaft -> housing (second gear);
- ``f1`` one-way clutch: rear carrier -> housing (first gear; it overruns in second and third,
  so the 1-2 upshift needs only the band, and the 2-3 upshift is a clutch-to-band handover).

The front carrier and the rear ring are the output shaft. With ``R = z_ring / z_sun`` (both sets
alike) the gear ratios ``w_input / w_output`` are, from Willis' relation of each set:

- first (c1, f1 holding the rear carrier): ``(1 + 2 R) / R``;
- second (c1, b1 holding the sun): ``(1 + R) / R``;
- third (c1, c2 locking the sun to the ring): 1.

The output drives the wheels through a final drive and compliant half shafts; the vehicle is a
mass with road load (rolling resistance, aerodynamic drag, grade). The engine is an inertia
driven by a full-load torque curve of its speed (a table) times the throttle, against its
friction. Scenario ``upshifts``: a launch from
rest in first (the forward clutch closing on the idling engine), the 1-2 upshift at 4 s, the
2-3 upshift at 8 s. Every parameter states its source; they are assumed (typical values for a
mid-size car of the 1960s-70s with this transmission), not measured, and the reason is given.
"""
from __future__ import annotations

from gearlib import Model
from gearlib.components.blocks import Constant, Product, TimeTable
from gearlib.components.friction import Brake, Clutch, OneWayClutch
from gearlib.components.rotational import (Damper, Fixed, IdealGear, IdealPlanetary, Inertia,
                                           SpeedSensor, SpringDamper, Torque)
from gearlib.components.tables import CombiTable1Ds
from gearlib.components.translational import IdealRollingWheel, Mass, RoadLoad
from gearlib.registry import Scenario, SystemSpec, register
from gearlib.sensitivity import plain_scenario_sensitivity

Z_SUN, Z_RING = 36, 80  # teeth of both sets
RATIO = Z_RING / Z_SUN
GEARS = {1: (1 + 2 * RATIO) / RATIO, 2: (1 + RATIO) / RATIO, 3: 1.0}

#: engine full-load torque [N.m] over speed [rad/s]
ENGINE_MAP = ((0.0, 150.0), (100.0, 220.0), (250.0, 300.0), (400.0, 280.0), (550.0, 200.0),
              (650.0, 0.0))

#: parameter -> (value, unit, source)
PARAMETERS = {
    "front.ratio": (RATIO, "1", "assumed: ring/sun teeth 80/36, which give the TorqueFlite's "
                                "ratios 2.45 / 1.45 / 1.00"),
    "rear.ratio": (RATIO, "1", "assumed: the same set as the front (ring/sun teeth 80/36)"),
    "engine.J": (0.25, "kg.m2", "assumed: a V8's crank, flywheel and converter housing"),
    "engine.w0": (100.0, "rad/s", "assumed: idle speed (955 rpm)"),
    "engine_friction.d": (0.3, "N.m.s/rad", "assumed: friction and pumping losses, 30 N.m at "
                                            "idle"),
    "input.J": (0.02, "kg.m2", "assumed: input shaft and clutch drums"),
    "front_ring.J": (0.03, "kg.m2", "assumed: front ring gear and c1 hub"),
    "sun.J": (0.02, "kg.m2", "assumed: sun shaft, its gears and the band drum"),
    "rear_carrier.J": (0.02, "kg.m2", "assumed: rear carrier with its planets"),
    "output.J": (0.05, "kg.m2", "assumed: output shaft, front carrier, rear ring, drive shaft"),
    "final_drive.ratio": (3.23, "1", "assumed: a common axle ratio of such cars"),
    "halfshaft.c": (8000.0, "N.m/rad", "assumed: two half shafts referred to one axle"),
    "halfshaft.d": (60.0, "N.m.s/rad", "assumed: tyre and shaft damping"),
    "wheels.J": (2.5, "kg.m2", "assumed: two driven wheels and brake discs"),
    "wheel.radius": (0.33, "m", "assumed: a 215/70 R15 tyre's rolling radius"),
    "vehicle.m": (1700.0, "kg", "assumed: a mid-size sedan with a driver"),
    "road.m_vehicle": (1700.0, "kg", "assumed: the vehicle's mass, for its weight"),
    "road.c_r": (0.012, "1", "assumed: bias-ply tyres on asphalt"),
    "road.c_d": (0.45, "1", "assumed: a 1970s sedan"),
    "road.area": (2.1, "m2", "assumed: frontal area of a mid-size sedan"),
    "c1.mu_k": (0.13, "1", "assumed: paper facings in ATF"),
    "c2.mu_k": (0.13, "1", "assumed: paper facings in ATF"),
    "b1.mu_k": (0.12, "1", "assumed: a band in ATF"),
    "c1.cgeo": (0.45, "m", "assumed: 4 friction faces of about 0.11 m mean radius"),
    "c2.cgeo": (0.35, "m", "assumed: 3 friction faces of about 0.12 m mean radius"),
    "b1.cgeo": (0.6, "m", "assumed: a band's wrap angle and drum radius as an effective radius"),
    "c1.fn_max": (9000.0, "N", "assumed: apply piston force at full line pressure"),
    "c2.fn_max": (9000.0, "N", "assumed: apply piston force at full line pressure"),
    "b1.fn_max": (8000.0, "N", "assumed: band servo force at full line pressure"),
}


#: throttle (times [s], values [1]): idle (holds about the idle speed against the engine
#: friction), then full load
THROTTLE = ((0.0, 0.2, 0.7), (0.15, 0.15, 1.0))
#: forward clutch command for the launch (times [s], values [1]): a slipping start at about a
#: third of its capacity, then fully applied
LAUNCH = ((0.0, 0.2, 0.6, 2.0, 2.4), (0.0, 0.0, 0.3, 0.35, 1.0))


def _schedule_sources():
    """Sources of the command tables' knots and the other settings made in :func:`build`."""
    out = {}
    for name, n, why in (("throttle", 3, "assumed: idle throttle 0.15 (it holds about the idle "
                                          "speed against the engine friction), full load from "
                                          "0.7 s"),
                         ("c1_cmd", 5, "assumed: the launch: c1 slips at about a third of its "
                                       "capacity, then applies fully"),
                         ("b1_cmd", 5, "assumed: the scenario's shifts: band on at 4 s (1-2), off "
                                       "at 8 s (2-3), 0.3 s ramps"),
                         ("c2_cmd", 3, "assumed: the scenario's 2-3 shift: c2 on at 8 s over 0.3 s")):
        for k in range(n):
            out[f"{name}.times[{k}]"] = out[f"{name}.values[{k}]"] = why
    for p in ("mu_k", "cgeo", "fn_max"):
        out[f"f1.{p}"] = ("assumed: a bare freewheel; its clutch is never applied (fn_max only "
                          "scales its event tolerances)")
    for body in ("engine", "rear_carrier", "output", "wheels"):
        out[f"{body}.phi0"] = "assumed: the origin of the angles"
    out["output.w0"] = out["wheels.w0"] = "assumed: the vehicle at rest"
    out["vehicle.s0"] = "assumed: the origin of the road"
    out["housing.phi0"] = "assumed: the origin of the angles"
    out["f1_cmd.k"] = "assumed: the freewheel's clutch is never applied"
    out["halfshaft.phi_rel0"] = "assumed: unstretched at rest"
    out["vehicle.L"] = "assumed: the vehicle as a point mass"
    out["road.rho_air"] = "assumed: air at 20 degC, sea level"
    out["road.grade"] = "assumed: a level road"
    out["road.g"] = "standard gravity (CGPM 1901)"
    out["road.v_eps"] = "library default: the rolling resistance's regularisation at standstill"
    for el in ("c1", "c2", "b1", "f1"):
        out[f"{el}.peak"] = "assumed: no breakaway peak (Coulomb friction in ATF)"
        out[f"{el}.w_stb"] = out[f"{el}.delta"] = "unused: no Stribeck drop (mu_s not set)"
    return out


def _value(name):
    return PARAMETERS[name][0]


def build(shift_12=4.0, shift_23=8.0, ramp=0.3):
    """The transmission and vehicle (module docstring); shift commands: the band applies over
    ``ramp`` seconds from ``shift_12`` and releases from ``shift_23`` while ``c2`` applies."""
    m = Model("simpson")
    v = _value
    m.housing = Fixed()
    # engine: inertia driven by its full-load curve times the throttle, with friction
    m.engine = Inertia(J=v("engine.J"), phi0=0.0, w0=v("engine.w0"))
    m.speed = SpeedSensor()
    m.engine_map = CombiTable1Ds(table=[list(r) for r in ENGINE_MAP])
    m.throttle = TimeTable(times=list(THROTTLE[0]), values=list(THROTTLE[1]))
    m.torque_demand = Product()
    m.engine_torque = Torque()
    m.engine_friction = Damper(d=v("engine_friction.d"))
    m.connect(m.engine.flange_b, m.speed.flange)
    m.connect(m.speed.w, m.engine_map.u)
    m.connect(m.engine_map.y1, m.torque_demand.u1)
    m.connect(m.throttle.y, m.torque_demand.u2)
    m.connect(m.torque_demand.y, m.engine_torque.tau)
    m.connect(m.engine_torque.flange, m.engine.flange_a)
    m.connect(m.engine.flange_a, m.engine_friction.flange_a)
    m.connect(m.engine_friction.flange_b, m.housing.flange)
    m.input = Inertia(J=v("input.J"))
    m.connect(m.engine.flange_b, m.input.flange_a)
    _gearset(m)
    _shift_elements(m, shift_12, shift_23, ramp)
    _vehicle(m)
    return m


def _gearset(m):
    v = _value
    m.front = IdealPlanetary(ratio=v("front.ratio"))
    m.rear = IdealPlanetary(ratio=v("rear.ratio"))
    m.front_ring = Inertia(J=v("front_ring.J"))
    m.sun = Inertia(J=v("sun.J"))
    m.rear_carrier = Inertia(J=v("rear_carrier.J"), phi0=0.0)
    m.output = Inertia(J=v("output.J"), phi0=0.0, w0=0.0)
    m.connect(m.front.ring, m.front_ring.flange_b)
    m.connect(m.front.sun, m.sun.flange_a)
    m.connect(m.rear.sun, m.sun.flange_a)
    m.connect(m.front.carrier, m.output.flange_a)
    m.connect(m.rear.ring, m.output.flange_a)
    m.connect(m.rear.carrier, m.rear_carrier.flange_a)


def _shift_elements(m, shift_12, shift_23, ramp):
    v = _value
    for name in ("c1", "c2"):
        m.add(name, Clutch(mu_k=v(f"{name}.mu_k"), cgeo=v(f"{name}.cgeo"),
                           fn_max=v(f"{name}.fn_max"), w_nominal=10.0))
    m.b1 = Brake(mu_k=v("b1.mu_k"), cgeo=v("b1.cgeo"), fn_max=v("b1.fn_max"), w_nominal=10.0)
    # a bare freewheel: its clutch is never applied (fn_max only scales its tolerances)
    m.f1 = OneWayClutch(mu_k=0.1, cgeo=0.1, fn_max=1000.0)
    m.connect(m.input.flange_b, m.c1.flange_a)
    m.connect(m.c1.flange_b, m.front_ring.flange_a)
    m.connect(m.input.flange_b, m.c2.flange_a)
    m.connect(m.c2.flange_b, m.sun.flange_b)
    m.connect(m.sun.flange_b, m.b1.flange_a)
    m.connect(m.housing.flange, m.f1.flange_a)       # w_rel = w_carrier >= 0: forward only
    m.connect(m.f1.flange_b, m.rear_carrier.flange_b)
    # shift commands (normalised apply forces): launch, 1-2 (band on), 2-3 (band off, c2 on)
    m.c1_cmd = TimeTable(times=list(LAUNCH[0]), values=list(LAUNCH[1]))
    m.b1_cmd = TimeTable(times=[0.0, shift_12, shift_12 + ramp, shift_23, shift_23 + ramp],
                         values=[0.0, 0.0, 1.0, 1.0, 0.0])
    m.c2_cmd = TimeTable(times=[0.0, shift_23, shift_23 + ramp], values=[0.0, 0.0, 1.0])
    m.f1_cmd = Constant(k=0.0)
    for el in ("c1", "b1", "c2", "f1"):
        m.connect(getattr(m, f"{el}_cmd").y, getattr(m, el).f_normalized)


def _vehicle(m):
    v = _value
    m.final_drive = IdealGear(ratio=v("final_drive.ratio"))
    m.halfshaft = SpringDamper(c=v("halfshaft.c"), d=v("halfshaft.d"))
    m.wheels = Inertia(J=v("wheels.J"), phi0=0.0, w0=0.0)
    m.wheel = IdealRollingWheel(radius=v("wheel.radius"))
    m.vehicle = Mass(m=v("vehicle.m"), s0=0.0)
    m.road = RoadLoad(m_vehicle=v("road.m_vehicle"), c_r=v("road.c_r"), c_d=v("road.c_d"),
                      area=v("road.area"))
    m.connect(m.output.flange_b, m.final_drive.flange_a)
    m.connect(m.final_drive.flange_b, m.halfshaft.flange_a)
    m.connect(m.halfshaft.flange_b, m.wheels.flange_a)
    m.connect(m.wheels.flange_b, m.wheel.flangeR)
    m.connect(m.wheel.flangeT, m.vehicle.flange_a)
    m.connect(m.vehicle.flange_b, m.road.flange)


COLUMNS = ["engine.w", "output.w", "sun.w", "front_ring.w", "rear_carrier.w", "vehicle.v",
           "c1.mode", "c2.mode", "b1.mode", "f1.mode", "c1.tau", "c2.tau", "b1.tau", "f1.tau",
           "halfshaft.tau", "engine_torque.tau"]
SIM_OPTIONS = {"rtol": 1e-7, "atol": 1e-9, "dt": 1e-3}
T_END = 12.0


def _run(sim, params, t_end=None, **_):
    return sim.run(t_end or T_END, params=params)


def _figure(res, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    t = res.time
    ax[0].plot(t, res["engine.w"], label="engine")
    ax[0].plot(t, res["output.w"], label="output")
    ax[0].plot(t, res["sun.w"], label="sun")
    ax[0].set_ylabel("speed [rad/s]")
    ax[0].legend()
    ax[1].plot(t, res["vehicle.v"] * 3.6)
    ax[1].set_ylabel("vehicle [km/h]")
    for el in ("c1", "c2", "b1", "f1"):
        ax[2].plot(t, res[f"{el}.tau"], label=el)
    ax[2].set_ylabel("element torque [N.m]")
    ax[2].set_xlabel("time [s]")
    ax[2].legend()
    fig.suptitle("Simpson three-speed automatic: launch and upshifts (gearlib)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


register(SystemSpec(
    name="simpson",
    description="three-speed Simpson planetary automatic (two sets on one sun, one-way clutch, "
                "band, two clutches) driving a vehicle with road load",
    build=build,
    scenarios={"upshifts": Scenario("upshifts", "launch in first, 1-2 at 4 s, 2-3 at 8 s, 12 s",
                                    _run, lambda res: {c: res[c] for c in COLUMNS}, _figure,
                                    plain_scenario_sensitivity(T_END))},
    default_scenario="upshifts",
    simulator_options=SIM_OPTIONS,
    units={n: u for n, (_, u, _) in PARAMETERS.items()},
    sources={**_schedule_sources(), **{n: s for n, (_, _, s) in PARAMETERS.items()}},
))
