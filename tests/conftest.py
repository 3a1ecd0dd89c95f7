import os as _os
import warnings

import pytest
from hypothesis import HealthCheck as _HC, settings as _settings

warnings.filterwarnings("ignore", message=".*Event support is experimental.*")


# The suite integrates on CasADi's virtual machine: the default 'auto' would compile every
# model's integrators in a background process competing with the tests for the cores.
# tests/test_jitcache.py tests compiled integrators and their cache in directories of its own.
_os.environ.setdefault("GEARLIB_JIT", "off")


@pytest.fixture
def tmp_out(tmp_path):
    return str(tmp_path / "out")


# ---- hypothesis profiles (tests/test_fuzz.py) -------------------------------------------------
# "ci" (default): 50 derandomized examples (test_fuzz.py scales them per property by its cost),
# so the suite stays fast and deterministic.
# "long": GEARLIB_FUZZ=long selects many random examples (GEARLIB_FUZZ_EXAMPLES, default 2000,
# scaled alike) with the example database, for fuzzing sessions. Neither has a deadline: a
# per-case wall-clock budget against hangs is enforced by the fuzz harness itself
# (GEARLIB_FUZZ_BUDGET).
_QUIET = [_HC.too_slow, _HC.data_too_large, _HC.filter_too_much]
_settings.register_profile("ci", max_examples=50, deadline=None, derandomize=True,
                           database=None, suppress_health_check=_QUIET, print_blob=True)
_settings.register_profile("long", max_examples=int(_os.environ.get("GEARLIB_FUZZ_EXAMPLES", 2000)),
                           deadline=None, suppress_health_check=_QUIET, print_blob=True)
_settings.load_profile("long" if _os.environ.get("GEARLIB_FUZZ") == "long" else "ci")


# ---- round-off perturbation (GEARLIB_ROUNDOFF) ------------------------------------------------
# GEARLIB_ROUNDOFF=up|down runs every Simulator of the suite with rtol and atol one ulp above or
# below what the test asked for: the arithmetic then differs in its last bits only, as on another
# machine. A test that holds with one and fails with another depends on round-off (a defect of
# the test or of the code); see docs/checks.md, "Round-off".
_ROUNDOFF = _os.environ.get("GEARLIB_ROUNDOFF")
if _ROUNDOFF:
    import math as _math

    from gearlib import Simulator as _Simulator

    if _ROUNDOFF not in ("up", "down"):
        raise ValueError(f"GEARLIB_ROUNDOFF={_ROUNDOFF!r}: use 'up' or 'down'")
    _toward = _math.inf if _ROUNDOFF == "up" else 0.0
    _init = _Simulator.__init__

    def _perturbed_init(self, model, *, rtol=1e-8, atol=1e-10, **kw):
        _init(self, model, rtol=_math.nextafter(rtol, _toward),
              atol=_math.nextafter(atol, _toward), **kw)

    _Simulator.__init__ = _perturbed_init
