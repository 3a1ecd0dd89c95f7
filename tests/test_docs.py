"""The worked example of docs/components.md runs as written and does what the page says."""
import pathlib
import re

import numpy as np

DOC = pathlib.Path(__file__).resolve().parent.parent / "docs" / "components.md"


def test_the_freewheel_example_of_writing_a_component():
    """Locked, both inertias accelerate at T / (J1 + J2) = 2 rad/s2; from t = 1 s the drive
    reverses, the load overruns at 2 rad/s and the drive shaft decelerates at 4 / 0.5."""
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)
    example = next(b for b in blocks if "class Freewheel" in b)
    scope = {}
    exec(compile(example, str(DOC), "exec"), scope)
    res = scope["res"]
    t, w1, w2 = res.time, res["J1.w"], res["J2.w"]
    locked, overrun = t < 1.0 - 1e-9, t > 1.0 + 1e-9
    np.testing.assert_allclose(w1[locked], 2.0 * t[locked], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(w2[locked], 2.0 * t[locked], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(w2[overrun], 2.0, rtol=1e-6)
    np.testing.assert_allclose(w1[overrun], 2.0 - 8.0 * (t[overrun] - 1.0), rtol=1e-6, atol=1e-6)
    assert [(round(e.time, 9), e.to_mode) for e in res.events if e.component == "fw"] == [(1.0, 1)]
    assert res["fw.mode"][0] == 0
