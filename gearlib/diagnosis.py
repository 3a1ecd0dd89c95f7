"""What a failed integration's last good state says about its cause, for the error message."""
from __future__ import annotations

import numpy as np

from .component import Hold


def failure_diagnosis(m, flat, dae, t, x, z, c, ts, seg):
    """What the last good state of a failed integration says about the cause: algebraic
    equations that have no solution there or are becoming singular, otherwise the state that
    changes fastest relative to its size; and a massless node at a sliding friction element.
    ``m``, ``flat``: the modes and flat system; ``seg``: the segment the mode began with."""
    out = []
    try:
        if dae.nz:
            g, J = (np.array(a) for a in dae.fn("zsolve")(z, np.concatenate([x, c, [t, ts]])))
            g = g.ravel()
            scale = 1.0 + np.max(np.abs(z))
            names = ", ".join(dae.z_names[:6])
            if not np.all(np.isfinite(g)) or np.max(np.abs(g)) > 1e-6 * scale:
                out.append(f"the algebraic equations for {names} have no solution there "
                           f"(residual {np.max(np.abs(g)):.3g})")
            else:
                J0 = np.array(dae.fn("zsolve")(seg.z0, np.concatenate([seg.x0, seg.c, [seg.t0, seg.ts]]))[1])
                with np.errstate(all="ignore"):
                    cond, cond0 = np.linalg.cond(J), np.linalg.cond(J0)
                if not np.isfinite(cond) or cond > 1e8 or cond > 30.0 * cond0:
                    out.append(f"the algebraic equations for {names} are becoming singular "
                               f"(condition number of their Jacobian {cond0:.3g} when the mode "
                               f"began, {cond:.3g} there): their solution turns back, which "
                               f"no continuous trajectory can follow")
        if dae.nx and not out:  # no algebraic cause: point at the state that runs away
            xdot = np.array(dae.fn("ode")(x, z, c, t, ts)[0]).ravel()
            nominal = np.array([max(abs(float(v.spec.nominal)), 1e-12) for v in dae.state_vars])
            with np.errstate(all="ignore"):
                rate = np.abs(xdot) / (np.abs(x) + nominal)
            rate = np.where(np.isfinite(rate), rate, np.inf)
            j = int(np.argmax(rate))
            if rate[j] > 0:
                out.append(f"the state changing fastest (relative to its size) is "
                           f"{dae.state_names[j]} = {x[j]:.6g} (d/dt = {xdot[j]:.3g} per s)")
    except Exception:  # noqa: BLE001 - a diagnosis must never hide the failure itself
        pass
    # elements not held rigid in this mode (a sliding one's slip speed may be algebraic)
    sliding = {el.name for el, code in zip(m.elements, dae.combo, strict=True)
               if not any(isinstance(e, Hold) for e in el.modeset.modes[code].equations)}
    notes = [msg for name, msg in getattr(flat, "massless_notes", ()) if name in sliding]
    text = ""
    if out:
        text += "; at the last good state " + "; ".join(out)
    if notes and dae.nz:
        text += ". Likely cause: " + " ".join(notes)
    return text


def sundials_message(exc):
    """The last line of a CasADi/SUNDIALS error: the solver's reason."""
    lines = [ln for ln in str(exc).splitlines() if ln.strip()]
    return lines[-1] if lines else repr(exc)
