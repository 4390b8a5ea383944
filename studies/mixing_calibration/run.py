"""Calibrate the plant's mixing chamber so that (13)-(14) approximate it.

The plant's flaps and fan (:mod:`mdfpyomo.plant.mixing`) are physics; the
grey-box model's (13)-(14) are fitted laws.  This study chooses the plant's
duct diameters ``D_hot``, ``D_amb``, fixed losses ``K_hot0``, ``K_amb0``,
the tube's resistance ``K_sys`` and the fan curve (``p_fan0``, ``V_fan_max``)
by least squares over the operating range of the flaps (a_c 10..20 %,
a_f 8..16 %, around the nominal 14.5/12 %) so that

    F_in,plant  ~ c_f K_f (1 - exp(-7.1 (a_c + a_f)/100))         (13)
    F_hot/F_amb ~ c_T K_T sqrt(a_c / a_f)                          (14)

with K_f, K_T the model's nominal values (nominal.toml) and the deliberate
mismatch factors ``c_f`` = 0.97, ``c_T`` = 0.94: the plant passes 3 % less
air and 6 % less hot gas per ambient air than the model's nominal
parameters say, which the fit to plant logs has to find.  What is left
after the fit (the shape errors that no K_f, K_T absorbs) is printed per
grid point and summarised; docs/plant.md quotes the summary.

    .venv/bin/python studies/mixing_calibration/run.py
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.optimize import least_squares

from mdfpyomo.parameters import load_parameters
from mdfpyomo.plant.mixing import mix
from mdfpyomo.plant.parameters import load_plant_parameters

C_F, C_T = 0.97, 0.94
A_C = np.arange(9.0, 19.1, 1.0)
A_F = np.arange(8.0, 17.1, 1.0)
#: Fitted plant parameters and their physical bounds: ducts 0.5-8 m, fixed
#: losses up to 3000, tube plus cyclones K 1.5-5 on the tube velocity, a fan
#: of 4-9 kPa shut-off pressure and 100-250 m^3/s free delivery.
NAMES = ("D_hot", "D_amb", "K_hot0", "K_amb0", "K_sys", "p_fan0", "V_fan_max")
LOWER = [0.5, 0.5, 0.0, 0.0, 1.5, 4000.0, 100.0]
UPPER = [8.0, 8.0, 3000.0, 3000.0, 5.0, 9000.0, 250.0]
SCALE = [1.0, 1.0, 50.0, 50.0, 1.0, 1000.0, 10.0]


def law(a_c, a_f, K_f, K_T):
    """(13) and (14): total flow, kg/s, and hot/ambient flow ratio."""
    return K_f * (1.0 - math.exp(-7.1 * (a_c + a_f) / 100.0)), K_T * math.sqrt(a_c / a_f)


def errors(mp, op, K_f, K_T, A_tube):
    """Relative errors of the plant against c_f (13) and c_T (14) on the grid."""
    rows = []
    for a_c in A_C:
        for a_f in A_F:
            m = mix(a_c, a_f, op.T_hot, op.T_amb, op.W_amb, mp, A_tube)
            F, r = law(a_c, a_f, K_f, K_T)
            rows.append((a_c, a_f, m.F_in / (C_F * F) - 1.0, (m.F_hot / m.F_amb) / (C_T * r) - 1.0))
    return np.array(rows)


def main() -> None:
    params = load_parameters()
    op, dp = params.operating, params.dryer
    pp = load_plant_parameters()
    A_tube = 0.25 * math.pi * pp.tube.D ** 2

    def residuals(theta):
        mp = dataclasses.replace(pp.mixing, **dict(zip(NAMES, theta)))
        e = errors(mp, op, dp.K_f, dp.K_T, A_tube)
        return np.concatenate([np.log1p(e[:, 2]), np.log1p(e[:, 3])])

    theta0 = [getattr(pp.mixing, n) for n in NAMES]
    fit = least_squares(residuals, theta0, bounds=(LOWER, UPPER), x_scale=SCALE)
    mp = dataclasses.replace(pp.mixing, **dict(zip(NAMES, fit.x)))
    e = errors(mp, op, dp.K_f, dp.K_T, A_tube)
    print("fitted:", ", ".join(f"{n} = {v:.4g}" for n, v in zip(NAMES, fit.x)))
    print(f"over a_c {A_C[0]:g}..{A_C[-1]:g} %, a_f {A_F[0]:g}..{A_F[-1]:g} % "
          f"({len(e)} points), against c_f = {C_F}, c_T = {C_T} times the model's laws:")
    print(f"  F_in  error: rms {100 * np.sqrt(np.mean(e[:, 2] ** 2)):.2f} %, "
          f"max {100 * np.max(np.abs(e[:, 2])):.2f} %")
    print(f"  ratio error: rms {100 * np.sqrt(np.mean(e[:, 3] ** 2)):.2f} %, "
          f"max {100 * np.max(np.abs(e[:, 3])):.2f} %")
    m = mix(op.a_c, op.a_f, op.T_hot, op.T_amb, op.W_amb, mp, A_tube)
    F, r = law(op.a_c, op.a_f, dp.K_f, dp.K_T)
    print(f"at the nominal flaps {op.a_c:g}/{op.a_f:g} %: plant F_in {m.F_in:.2f} kg/s "
          f"(model {F:.2f}), ratio {m.F_hot / m.F_amb:.3f} (model {r:.3f}), "
          f"T_in {m.T_in:.1f} degC, suction {m.dp_b:.0f} Pa, fan {m.dp_fan:.0f} Pa, "
          f"{m.V:.1f} m^3/s")


if __name__ == "__main__":
    main()
