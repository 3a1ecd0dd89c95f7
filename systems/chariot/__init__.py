"""The NASA Chariot two-speed dual-clutch gearbox (the main validation system).

``parameters`` holds every number with its source, ``model`` composes the gearbox from library
components, ``scenarios`` the paper's up- and downshift; importing this package registers the
``chariot`` system with the command line.
"""
from gearlib.registry import Scenario, SystemSpec, register

from . import model, scenarios
from .parameters import PARAMETERS


def _scenario(name):
    def run(sim, params, **_):
        return scenarios.run(name, sim, params)

    def fig(res, path):
        return scenarios.figure(res, path, title=f"Chariot gearbox: {name} (gearlib)")

    def sens(sim, outputs, wrt, params, mode):
        return scenarios.sensitivity(name, sim, outputs, wrt, params, mode)[0]

    return Scenario(name, scenarios.SCENARIOS[name]["description"], run, scenarios.columns, fig,
                    sens)


register(SystemSpec(
    name="chariot",
    description="NASA Chariot two-speed dual-clutch gearbox (motors, PID, EMA clutches, dyno)",
    build=model.build,
    scenarios={n: _scenario(n) for n in scenarios.SCENARIOS},
    default_scenario="upshift",
    simulator_options={"rtol": 1e-7, "atol": 1e-9, "dt": 1e-3},
    units={n: e.unit for n, e in PARAMETERS.items()},
    sources={n: e.source for n, e in PARAMETERS.items()},
))
