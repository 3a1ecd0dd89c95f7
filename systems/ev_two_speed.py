"""The Chariot's two-speed gearbox and motors driving one wheel pod of a rover.

The gearbox, motors, PID speed loops, EMA clutch coils and their parameters are the Chariot
model's (:mod:`gearlib.systems.chariot.model`, every number with its source there); instead of
the test rig's dynamometer, the output shaft drives a wheel pod: the steering and differential
gearboxes and the pod's two wheels as one reduction and one rolling wheel, the pod's share of
the rover as a mass, and a road load (rolling resistance in regolith, a grade, no air). The
paper: "Each pod is driven by a motor/gearbox assembly"; the low gear gives "a vehicle speed of
about 3 mph", the high gear "a vehicle top speed of 12 mph"; the rover carries astronauts and
cargo on the Moon.

Each clutch's loss heats its disk pack (a heat capacity), which conducts to the housing, so the
packs' temperatures through the shift are results (``clutch_high_pack.T``).

Scenario ``launch_upshift``: from rest in low gear, the motors' speed set point ramps to the
Chariot's 800 rpm over ``t_launch`` (the rover accelerates to about 3 mph), then the paper's
1-s cross-ramp upshift at ``t_shift`` (to about 12 mph).
"""
from __future__ import annotations

import math

from gearlib.components.blocks import Ramp
from gearlib.components.friction import FREE, STUCK
from gearlib.components.rotational import IdealGear, Inertia
from gearlib.components.thermal import FixedTemperature, HeatCapacitor, ThermalConductor
from gearlib.components.translational import IdealRollingWheel, Mass, RoadLoad
from gearlib.registry import Scenario, SystemSpec, register
from gearlib.steady import steady_state
from gearlib.units import convert

from .chariot import model as chariot
from .chariot.parameters import PARAMETERS, chariot_parameters

MPH = convert(1.0, "mph", "m/s")
#: pod and vehicle: parameter -> (value, unit, source)
POD = {
    "pod.ratio": (-1.0, "1", "assumed: the steering and differential gearboxes' ratio folded into "
                             "the wheel radius (the paper gives neither); the sign makes the "
                             "rover drive forward, +s (the gearbox output turns opposite to the "
                             "motors, Eq. 3)"),
    "wheel.radius": (1.34112 / (50.0 * 2 * math.pi / 60), "m",
                     "assumed: the rolling radius that gives 3 mph at the low gear's 50 rpm "
                     "output (paper: 800 rpm motor speed, 50 rpm output, 'a vehicle speed of "
                     "about 3 mph')"),
    "wheels.J": (1.0, "kg.m2", "assumed: two wheels of a pod with their hubs"),
    "rover.m": (500.0, "kg", "assumed: a sixth of a 3000-kg rover (six pods; the paper gives no "
                             "mass)"),
    "road.m_vehicle": (500.0, "kg", "assumed: the pod's share of the rover, for its weight"),
    "road.c_r": (0.05, "1", "assumed: rolling resistance of wheels in loose regolith"),
    "road.rho_air": (0.0, "kg/m3", "the Moon has no atmosphere"),
    "road.g": (1.625, "m/s2", "lunar surface gravity"),
    "road.grade": (0.0, "rad", "assumed: level ground"),
    "t_launch": (3.0, "s", "assumed: the set point's ramp from rest to 800 rpm"),
    **{f"{c}_pack.C": (250.0, "J/K", "assumed: about 0.55 kg of steel disks and plates "
                                     "(c_p 460 J/(kg K)) per clutch pack")
       for c in ("clutch_low", "clutch_high")},
    **{f"{c}_pack.T0": (293.15, "K", "assumed: the gearbox at 20 degC at the start")
       for c in ("clutch_low", "clutch_high")},
    **{f"{c}_cooling.G": (1.5, "W/K", "assumed: conduction from a pack to the gearbox housing "
                                      "(no air on the Moon)")
       for c in ("clutch_low", "clutch_high")},
    "housing_T.T": (293.15, "K", "assumed: the gearbox housing held at 20 degC"),
}
T_SHIFT = 6.0
T_END = 26.0


def build(overrides=None):
    """The gearbox and motors of the Chariot driving a wheel pod (module docstring)."""
    m, P = chariot.model_parameters("ev_two_speed", overrides)
    P["t_launch"] = m.parameter("t_launch", POD["t_launch"][0], "s", "set point ramp time")
    # the motors' speed set point: a ramp from rest to Omega_set over t_launch
    chariot.drive(m, P, Ramp(height=P["Omega_set"], duration=P["t_launch"], offset=0.0,
                             start_time=0.0))
    chariot.gearbox(m, P)
    chariot.clutches(m, P, heat_ports=True)
    chariot.coils(m, P)
    _clutch_heat(m)
    v = {k: val for k, (val, _, _) in POD.items()}
    m.pod = IdealGear(ratio=v["pod.ratio"])
    m.wheels = Inertia(J=v["wheels.J"])
    m.wheel = IdealRollingWheel(radius=v["wheel.radius"])
    m.rover = Mass(m=v["rover.m"], s0=0.0)
    m.road = RoadLoad(m_vehicle=v["road.m_vehicle"], c_r=v["road.c_r"], rho_air=v["road.rho_air"],
                      c_d=0.0, area=0.0, g=v["road.g"], grade=v["road.grade"])
    m.connect(m.shaft_c2L.flange_b, m.pod.flange_a)
    m.connect(m.pod.flange_b, m.wheels.flange_a)
    m.connect(m.wheels.flange_b, m.wheel.flangeR)
    m.connect(m.wheel.flangeT, m.rover.flange_a)
    m.connect(m.rover.flange_b, m.road.flange)
    return m


def _clutch_heat(m):
    """Each clutch's loss heats its pack (a heat capacity), which conducts to the housing."""
    v = {k: val for k, (val, _, _) in POD.items()}
    m.housing_T = FixedTemperature(T=v["housing_T.T"])
    for c in ("clutch_low", "clutch_high"):
        pack = m.add(f"{c}_pack", HeatCapacitor(C=v[f"{c}_pack.C"], T0=v[f"{c}_pack.T0"]))
        cooling = m.add(f"{c}_cooling", ThermalConductor(G=v[f"{c}_cooling.G"]))
        m.connect(getattr(m, c).heat_port, pack.port)
        m.connect(pack.port, cooling.port_a)
        m.connect(cooling.port_b, m.housing_T.port)


START_MODE = {"clutch_low": STUCK, "clutch_high": FREE}
#: the other settings made in :func:`build` and :func:`run`
SOURCES = {
    "setpoint.offset": "the rover at rest",
    "setpoint.start_time": "the launch starts the run",
    "rover.s0": "the origin of the road",
    "rover.L": "the pod's share of the rover as a point mass",
    "wheels.phi0": "the origin of the angles",
    "road.c_d": "the Moon has no atmosphere (no drag)",
    "road.area": "the Moon has no atmosphere (no drag)",
    "road.v_eps": "library default: the rolling resistance's regularisation at standstill",
}


def run(sim, params=None, t_end=None, tape=False, **_):
    """From rest in low gear (a steady state at zero speed, the low clutch's coil at its
    current), the launch and the upshift at ``T_SHIFT``."""
    params = dict(params or {})
    p = chariot_parameters({})
    params.setdefault("t_shift", T_SHIFT)
    params.setdefault("V_low_0", p["V_cmax"])
    params.setdefault("V_high_1", p["V_cmax"])
    ss = steady_state(sim, START_MODE, 0.0, guess={"motor1.rotor.w": 0.0}, params=params)
    return sim.run(t_end or T_END, params=params, initial_mode=START_MODE, initial_state=ss,
                   tape=tape)


COLUMNS = ["rover.v", "motor1.rotor.w", "clutch_low_pack.T", "clutch_high_pack.T", "clutch_low.mode",
           "clutch_high.mode", "clutch_low.tau", "clutch_high.tau", "shaft_c2L.tau", "motor1.inductor.i"]


def _columns(res):
    if "rover_speed_mph" not in res:
        res.add_signal("rover_speed_mph", res["rover.v"] / MPH, "mph", "rover speed")
    return COLUMNS + ["rover_speed_mph"]


def _figure(res, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    t = res.time
    ax[0].plot(t, res["rover.v"] / MPH)
    ax[0].set_ylabel("rover [mph]")
    ax[1].plot(t, res["clutch_low.tau"], label="low clutch")
    ax[1].plot(t, res["clutch_high.tau"], label="high clutch")
    ax[1].set_ylabel("clutch torque [N.m]")
    ax[1].legend()
    for c in ("clutch_low", "clutch_high"):
        ax[2].plot(t, res[f"{c}_pack.T"] - 273.15, label=c.replace("_", " "))
    ax[2].set_ylabel("pack temperature [degC]")
    ax[2].set_xlabel("time [s]")
    ax[2].legend()
    fig.suptitle("Chariot gearbox in a rover pod: launch and upshift (gearlib)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


SIM_OPTIONS = {"rtol": 1e-7, "atol": 1e-9, "dt": 1e-3}

register(SystemSpec(
    name="ev_two_speed",
    description="the Chariot's two-speed gearbox and motors driving a rover's wheel pod on the "
                "Moon: launch in low, upshift (clutch temperatures)",
    build=build,
    scenarios={"launch_upshift": Scenario(
        "launch_upshift", f"from rest in low gear to 800 rpm motor speed, upshift at {T_SHIFT} s",
        run, _columns, _figure)},
    default_scenario="launch_upshift",
    simulator_options=SIM_OPTIONS,
    units={**{n: e.unit for n, e in PARAMETERS.items()},
           **{n: u for n, (_, u, _) in POD.items()}},
    sources={**chariot.COMPONENT_SOURCES, **{n: e.source for n, e in PARAMETERS.items()},
             **SOURCES,
             **{n: s for n, (_, _, s) in POD.items()}},
))
