"""The NASA Chariot two-speed dual-clutch gearbox (the main validation system).

``parameters`` holds every number with its source, ``model`` composes the gearbox from library
components, ``scenarios`` the paper's up- and downshift; importing this package registers the
``chariot`` system with the command line.
"""
from gearlib.registry import Metric, Scenario, SystemSpec, register

from . import model, scenarios
from .metrics import METRICS as SHIFT_METRICS
from .parameters import PARAMETERS


def _optimise(name, objective, deadline=None, knots=3, max_iter=30, sets=None, out=None):
    from .optimise import optimise
    return optimise(name, objective, deadline=deadline, knots=knots, max_iter=max_iter,
                    sets=sets, out=out)


def _calibrate(params=None, targets="all", max_iter=20, sets=None, log=print):
    from .calibrate import run
    return run(params=params, targets=targets, max_iter=max_iter, sets=sets, log=log)


def _scenario(name):
    def run(sim, params, profile=None, t_end=None, tape=False, **_):
        if profile:  # a schedule from gearlib optimise: the model with those voltage knots
            from gearlib.simulate import Simulator
            from .optimise import load_profile
            sim = Simulator(model.build(schedule=load_profile(profile)), **SIM_OPTIONS)
        return scenarios.run(name, sim, params, t_end=t_end, tape=tape)

    def fig(res, path):
        return scenarios.figure(res, path, title=f"Chariot gearbox: {name} (gearlib)")

    def sens(sim, outputs, wrt, params, mode, t_end=None):
        return scenarios.sensitivity(name, sim, outputs, wrt, params, mode, t_end=t_end)[0]

    def derivatives(sim, res, outputs, wrt, mode):
        return scenarios.analysis_of(sim, res, outputs, wrt).run(mode)

    return Scenario(name, scenarios.SCENARIOS[name]["description"], run, scenarios.columns, fig,
                    sens, derivatives)


def _metric_values(res, scenario):
    from .metrics import shift_metrics
    return shift_metrics(res, scenario)


#: the named metrics of a shift: the functionals (exact derivatives), then the sample-based
#: timings of ``metrics.shift_metrics`` (docs/validation.md); the shift starts at 3 s
METRICS = {
    "clutch_heat_J": Metric("heat in both clutch packs over the run", "J",
                            "int:clutch_power_W@0:{t_end}"),
    "peak_output_torque_lbin": Metric("largest output shaft torque after the shift starts",
                                      "lb.in", "max:output_torque_lbin@3:{t_end}"),
    "peak_motor_current_A": Metric("largest motor current after the shift starts", "A",
                                   "max:motor_current_A@3:{t_end}"),
    "final_output_speed_rpm": Metric("output speed at the end of the run", "rpm",
                                     "output_speed_rpm@{t_end}"),
    **{n: Metric(d, u) for n, (d, u) in SHIFT_METRICS.items()},
}


SIM_OPTIONS = {"rtol": 1e-7, "atol": 1e-9, "dt": 1e-3}

register(SystemSpec(
    name="chariot",
    description="NASA Chariot two-speed dual-clutch gearbox (motors, PID, EMA clutches, dyno)",
    build=model.build,
    scenarios={n: _scenario(n) for n in scenarios.SCENARIOS},
    default_scenario="upshift",
    simulator_options=SIM_OPTIONS,
    optimise=_optimise,
    objectives={
        "smoothness": "integral of (output shaft torque - load torque)^2 over the run [N2.m2.s]",
        "energy": "heat in both clutch packs over the run [J]",
        "duration": "time the on-coming clutch locks [s]"},
    calibrate=_calibrate,
    units={n: e.unit for n, e in PARAMETERS.items()},
    sources={**model.COMPONENT_SOURCES, **{n: e.source for n, e in PARAMETERS.items()}},
    fixed=scenarios.FIXED,
    metrics=METRICS,
    metric_values=_metric_values,
))
