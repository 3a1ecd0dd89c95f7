"""Every parameter that ``gearlib params`` lists either takes effect or is refused by ``--set``
with the reason: none is accepted and ignored."""
import json

import numpy as np
import pytest

import gearlib
from gearlib.cli import main as cli_main
from gearlib.errors import GearlibError
from gearlib.registry import get
from gearlib.systems.chariot import scenarios

#: listed, settable, and without effect at the Chariot's values (said here, so that a new one
#: fails the test): the coil's gap terms multiply the dynamic air gap h_d, which is 0; the
#: motors' voltage limit is not reached (the PID output peaks at 116 V of 300 V)
NO_EFFECT_AT_THESE_VALUES = {
    "coil_low.N_d": "multiplies h_d = 0", "coil_high.N_d": "multiplies h_d = 0",
    "coil_low.k_s": "multiplies h_d = 0", "coil_high.k_s": "multiplies h_d = 0",
    "V_m_max": "the PID output stays below the limit in the upshift",
}
T_END = 4.5  # s: the shift's ramp runs from 3 to 4 s


def _changed(value):
    """Another value, close enough to keep the scenario's start (a stuck low clutch)."""
    return 1.0 if value is None else (1e-5 if value == 0 else value * 1.05)


def test_every_listed_chariot_parameter_takes_effect_or_is_refused(capsys):
    """Each of the parameters ``gearlib params chariot`` lists is set to another value for an
    upshift to 4.5 s: the run's results differ from the default run's, or the set is refused
    with the reason the listing gives (start values from the steady state, parameters the
    model's structure leaves out)."""
    assert cli_main(["params", "chariot", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    spec = get("chariot")
    sim = gearlib.Simulator(spec.build(), **spec.simulator_options)
    base = scenarios.run("upshift", sim, {}, t_end=T_END).values()
    silent = []
    for r in rows:
        name, new = r["name"], _changed(r["value"])
        if not r["settable"]:
            with pytest.raises(GearlibError) as info:
                scenarios.run("upshift", sim, {name: new}, t_end=T_END)
            assert r["not_settable_because"][:40] in str(info.value), name
            continue
        res = scenarios.run("upshift", sim, {name: new}, t_end=T_END)
        same = res.values().shape == base.shape and np.array_equal(res.values(), base)
        if same and name not in NO_EFFECT_AT_THESE_VALUES:
            silent.append(name)
        if not same and name in NO_EFFECT_AT_THESE_VALUES:
            silent.append(f"{name} (listed as without effect, but it has one)")
    assert not silent
    assert sum(not r["settable"] for r in rows) >= 40  # the start values, cgeo, I_sat, Tf ...
