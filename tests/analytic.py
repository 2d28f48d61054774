"""An independent reference for the contact tests: the impact ODE integrated numerically."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from comparison import laws


def impact(ystar, rstar, mstar, v, e, clip):
    """Integrate m* δ'' = −F(δ, δ') from first touch to separation; (t_c, δmax, Fmax, v_out)."""

    def rhs(t, y):
        return [
            y[1],
            -laws.hertz_normal_force(y[0], y[1], ystar, rstar, mstar, e, clip=clip) / mstar,
        ]

    def apart(t, y):
        return y[0]

    apart.terminal = True
    apart.direction = -1
    t_scale = (mstar**2 / (ystar**2 * rstar * v)) ** 0.2
    sol = solve_ivp(
        rhs,
        (0.0, 20 * t_scale),
        [1e-18, v],
        events=apart,
        rtol=1e-11,
        atol=1e-20,
        dense_output=True,
        max_step=t_scale / 200,
    )
    tc = sol.t_events[0][0]
    t = np.linspace(0.0, tc, 20001)
    d, vd = sol.sol(t)
    f = laws.hertz_normal_force(d, vd, ystar, rstar, mstar, e, clip=clip)
    return tc, d.max(), np.max(f), -sol.y_events[0][0][1]
