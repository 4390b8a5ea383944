"""Drying tube of the plant: air and fibre along the tube length l, eq. (25).

The fibres cross the 100 m tube in a few seconds, less than one 5 s sample,
so within a sample the tube is quasi-steady: one ODE in ``l`` from inlet to
outlet, solved with :func:`scipy.integrate.solve_ivp` every sample with the
wall temperatures of that sample held.

States along l (all flows, so that water and energy are linear invariants
of the integrator and close to round-off):

=========  =======  =================================================
``m_w``    kg/s     water vapour carried by the air, ``F_da r``
``H_a``    kW       enthalpy flow of the air, ``F_da H(T_a, r)``
``x``      kg/kg    fibre moisture, dry basis (``X = x/(1+x)`` wet basis)
``H_p``    kW       enthalpy flow of the fibre, ``q_d (C_pf + C_pw x) T_p``
``Q_w``    kW       heat passed to the wall so far
``T_wb``   degC     wet bulb of the local air (carried, not re-solved)
=========  =======  =================================================

with ``F_da`` the dry-air flow, ``q_d = q_f (1 - X0)`` the dry-fibre flow,
``H(T, r) = 1.006 T + r (2490 + 1.86 T)`` eq. (6) per kg of *dry* air with
the mixing ratio ``r`` (the textbook basis; the model uses the paper's
one-W form).

Equations, per metre of tube:

- drying, eq. (25) with the fibre's surface-to-volume ratio
  ``S = 2/L_f + 4/d_f`` and the regime factor ``v`` written out::

      mdot' = phi(x) a_p U_p (T_a - T_wb) / dH_w(T_wb)
      a_p   = eps_p S q_d / (rho_p u_p)        exposed fibre area per metre
      dx/dl = -mdot' / q_d

  ``u_p = slip u_a`` is the fibre velocity, ``u_a`` the local air velocity
  (ideal-gas humid air, so hotter air flies faster and dries for a shorter
  time), ``dH_w = 2490 + (1.86 - C_pw) T_wb`` kJ/kg the latent heat.  Since
  ``a_p`` grows with ``q_d``, ``dx/dl`` itself does not depend on the fibre
  load; the load acts through the air it cools and humidifies.
- drying regime: ``s = (x - x_eq)/(x_cr - x_eq)``,
  ``phi = s^n / (1 + s^n)`` (constant rate, ``phi -> 1``, while the fibre is
  wet; a falling rate ``~ s^n`` as bound water goes), with the equilibrium
  moisture ``x_eq(T_a, RH)`` of wood from the Hailwood-Horrobin fit of the
  USDA Wood Handbook (Simpson 1973; T clipped to 0..100 degC, its range).
- heat to the fibre ``Q_p' = a_p U_p (T_a - T_p)``; vapour leaves the fibre
  with ``h_v = 2490 + 1.86 T_p`` kJ/kg::

      dH_p/dl = Q_p' - mdot' h_v
      dH_a/dl = -Q_p' + mdot' h_v - q_w'
      dm_w/dl = mdot'
      dQ_w/dl = q_w' = U_i (F_da/F_ref)^0.8 pi D (T_a - T_t(l))

  ``T_t(l)`` interpolates the wall segments linearly between their centres.
- wet bulb, from the adiabatic-saturation residual ``R(T, r, T_wb) = 0`` of
  :mod:`mdfpyomo.properties` by implicit differentiation::

      dT_wb/dl = -(R_T dT_a/dl + R_r dr/dl) / R_Twb

Closure: water ``q_d x + F_da r`` and energy ``H_a + H_p + Q_w`` are the same
at inlet and outlet; :class:`TubeResult` reports both relative errors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from mdfpyomo.plant.mixing import R_DRY, temperature_from_enthalpy
from mdfpyomo.plant.parameters import TubeParameters
from mdfpyomo.properties import EPSILON, HYLAND_WEXLER, T_ZERO

# Hyland-Wexler coefficients shared with mdfpyomo.properties.saturation_pressure;
# the integrand needs the pressure *and* its slope, in scalar math for speed.
_C8, _C9, _C10, _C11, _C12, _C13 = HYLAND_WEXLER


def _p_ws(T: float) -> tuple[float, float]:
    """Saturation pressure (Pa) over water and its slope (Pa/K) at T (degC)."""
    T_K = T + T_ZERO
    ln_p = _C8 / T_K + _C9 + _C10 * T_K + _C11 * T_K**2 + _C12 * T_K**3 + _C13 * math.log(T_K)
    dln = -_C8 / T_K**2 + _C10 + 2.0 * _C11 * T_K + 3.0 * _C12 * T_K**2 + _C13 / T_K
    p = math.exp(ln_p)
    return p, p * dln


def _wb_residual(T: float, r: float, T_wb: float, p_atm: float):
    """Residual of the wet-bulb balance and its partial derivatives (T, r, T_wb).

    The same balance as :func:`mdfpyomo.properties.psychrometric_wet_bulb_residual`
    (mixing ratio ``r`` instead of ``W``).
    """
    p_s, dp_s = _p_ws(T_wb)
    den = p_atm - p_s
    r_s = EPSILON * p_s / den
    dr_s = EPSILON * p_atm * dp_s / den**2
    R = r * (2501.0 + 1.86 * T - 4.186 * T_wb) - (2501.0 - 2.326 * T_wb) * r_s \
        + 1.006 * (T - T_wb)
    R_T = 1.86 * r + 1.006
    R_r = 2501.0 + 1.86 * T - 4.186 * T_wb
    R_wb = -4.186 * r + 2.326 * r_s - (2501.0 - 2.326 * T_wb) * dr_s - 1.006
    return R, R_T, R_r, R_wb


def wet_bulb(T: float, r: float, p_atm: float, guess: float = 45.0) -> float:
    """Thermodynamic wet bulb, degC, of air at T (degC) with mixing ratio r (Newton)."""
    T_wb = min(guess, T)
    for _ in range(50):
        R, _, _, R_wb = _wb_residual(T, r, T_wb, p_atm)
        step = R / R_wb
        T_wb -= step
        if abs(step) < 1e-11:
            break
    return T_wb


def equilibrium_moisture(T: float, RH: float) -> float:
    """Equilibrium moisture of wood, kg/kg dry basis, at T (degC) and RH (%).

    Hailwood-Horrobin two-hydrate fit (Simpson 1973, USDA Wood Handbook,
    metric form); T is clipped to 0..100 degC, the range of the fit.
    """
    T = min(max(T, 0.0), 100.0)
    h = min(max(RH, 0.0), 99.0) / 100.0
    W = 349.0 + 1.29 * T + 0.0135 * T * T
    K = 0.805 + 0.000736 * T - 0.00000273 * T * T
    K1 = 6.27 - 0.00938 * T - 0.000303 * T * T
    K2 = 1.91 + 0.0407 * T - 0.000293 * T * T
    Kh = K * h
    c = K1 * K2 * Kh * Kh
    M = 1800.0 / W * (Kh / (1.0 - Kh) + (K1 * Kh + 2.0 * c) / (1.0 + K1 * Kh + c))
    return M / 100.0


@dataclass(frozen=True)
class TubeInlet:
    """Everything entering the tube during one sample."""

    F_da: float    #: dry-air flow, kg/s
    r_in: float    #: inlet mixing ratio, kg/kg dry air
    T_in: float    #: inlet air temperature, degC
    q_d: float     #: dry-fibre flow, kg/s
    x_in: float    #: inlet fibre moisture, dry basis, kg/kg
    d_f: float     #: fibre diameter, m


@dataclass(frozen=True)
class TubeResult:
    """Outlet state of one tube solve."""

    T_out: float         #: air temperature at the outlet, degC
    r_out: float         #: outlet mixing ratio, kg/kg dry air
    W_out: float         #: outlet specific humidity, kg/kg
    x_out: float         #: outlet fibre moisture, dry basis
    X_out: float         #: outlet fibre moisture, wet basis, %
    T_p_out: float       #: fibre temperature at the outlet, degC
    T_wb_out: float      #: outlet wet bulb (carried along l), degC
    E: float             #: evaporated water, kg/s
    Q_wall: float        #: heat to the wall, kW
    Q_seg: np.ndarray    #: heat to each wall segment, kW
    water_error: float   #: |water in - water out| / water in
    energy_error: float  #: |energy in - energy out| / energy in
    n_rhs: int           #: integrand evaluations


class Tube:
    """The quasi-steady tube solve of one sample.

    Parameters
    ----------
    p : tube parameters.
    n_seg : number of wall segments.
    p_atm : pressure in the tube, Pa.
    """

    def __init__(self, p: TubeParameters, n_seg: int, p_atm: float):
        self.p = p
        self.n_seg = int(n_seg)
        self.p_atm = p_atm
        self.A = 0.25 * math.pi * p.D**2
        self.bounds = np.linspace(0.0, p.L, self.n_seg + 1)
        self._guess_wb = 45.0

    def _rhs_factory(self, inlet: TubeInlet, T_t: list[float]):
        p, p_atm, A = self.p, self.p_atm, self.A
        F_da, q_d = inlet.F_da, inlet.q_d
        S = 2.0 / p.L_f + 4.0 / inlet.d_f
        # exposed area per metre is k_area / u_p
        k_area = p.eps_p * S * q_d / p.rho_p
        U_p, C_pf, C_pw = p.U_p, p.C_pf, p.C_pw
        x_cr, n = p.x_cr, p.n_fall
        k_wall = p.U_i * (F_da / p.F_ref) ** 0.8 * math.pi * p.D / 1000.0  # kW/m/K
        k_vel = F_da * R_DRY / (p_atm * A) * p.slip
        n_seg, dl_seg = self.n_seg, p.L / self.n_seg
        T_t = list(T_t)

        def rhs(l, y):
            m_w, H_a, x, H_p, _, T_wb = y.tolist()
            r = m_w / F_da
            T_a = (H_a / F_da - 2490.0 * r) / (1.006 + 1.86 * r)
            T_p = H_p / (q_d * (C_pf + C_pw * x))
            u_p = k_vel * (T_a + T_ZERO) * (1.0 + r / EPSILON)
            a_p = k_area / u_p
            p_ws, _ = _p_ws(T_a)
            RH = 100.0 * (p_atm * r / (EPSILON + r)) / p_ws
            x_eq = equilibrium_moisture(T_a, RH)
            s = (x - x_eq) / (x_cr - x_eq)
            sn = abs(s) ** n
            phi = math.copysign(sn / (1.0 + sn), s)
            dH_w = 2490.0 + (1.86 - C_pw) * T_wb
            mdot = phi * a_p * U_p * (T_a - T_wb) / (1000.0 * dH_w)
            Q_p = a_p * U_p * (T_a - T_p) / 1000.0
            # wall temperature: linear between segment centres
            z = l / dl_seg - 0.5
            if z <= 0.0:
                T_w = T_t[0]
            elif z >= n_seg - 1:
                T_w = T_t[-1]
            else:
                i = int(z)
                T_w = T_t[i] + (z - i) * (T_t[i + 1] - T_t[i])
            q_w = k_wall * (T_a - T_w)
            h_v = 2490.0 + 1.86 * T_p
            dH_a = -Q_p + mdot * h_v - q_w
            dH_p = Q_p - mdot * h_v
            dr = mdot / F_da
            dT = (dH_a / F_da - (2490.0 + 1.86 * T_a) * dr) / (1.006 + 1.86 * r)
            _, R_T, R_r, R_wb = _wb_residual(T_a, r, T_wb, p_atm)
            dT_wb = -(R_T * dT + R_r * dr) / R_wb
            return [mdot, dH_a, -mdot / q_d, dH_p, q_w, dT_wb]

        return rhs

    def inlet_state(self, inlet: TubeInlet) -> np.ndarray:
        """State vector at l = 0."""
        p = self.p
        m_w = inlet.F_da * inlet.r_in
        H_a = inlet.F_da * (1.006 * inlet.T_in + inlet.r_in * (2490.0 + 1.86 * inlet.T_in))
        H_p = inlet.q_d * (p.C_pf + p.C_pw * inlet.x_in) * p.T_fin
        T_wb = wet_bulb(inlet.T_in, inlet.r_in, self.p_atm, self._guess_wb)
        self._guess_wb = T_wb
        return np.array([m_w, H_a, inlet.x_in, H_p, 0.0, T_wb])

    def solve(self, inlet: TubeInlet, T_t, dense: bool = False, rtol: float | None = None):
        """Integrate from inlet to outlet with wall temperatures ``T_t`` (degC).

        ``rtol`` overrides the parameters' relative tolerance (the steady
        state's fixed point needs a smoother map than a step does).

        Returns
        -------
        TubeResult, and the ``solve_ivp`` solution if ``dense``.
        """
        p = self.p
        rtol = p.rtol if rtol is None else rtol
        y0 = self.inlet_state(inlet)
        scale = np.array([max(abs(y0[0]), 0.1), abs(y0[1]), 1.0, abs(y0[3]), 0.01 * abs(y0[1]),
                          100.0])
        rhs = self._rhs_factory(inlet, T_t)
        sol = solve_ivp(rhs, (0.0, p.L), y0, method="RK45", t_eval=self.bounds,
                        rtol=rtol, atol=rtol * scale, dense_output=dense)
        if not sol.success:
            raise RuntimeError(f"tube integration failed: {sol.message}")
        y1 = sol.y[:, -1]
        m_w, H_a, x, H_p, Q_w, T_wb = y1
        r = m_w / inlet.F_da
        T_out = temperature_from_enthalpy(H_a / inlet.F_da, r)
        T_p = H_p / (inlet.q_d * (p.C_pf + p.C_pw * x))
        water_in = y0[0] + inlet.q_d * y0[2]
        water_out = m_w + inlet.q_d * x
        energy_in = y0[1] + y0[3]
        energy_out = H_a + H_p + Q_w
        res = TubeResult(
            T_out=float(T_out), r_out=float(r), W_out=float(r / (1.0 + r)), x_out=float(x),
            X_out=float(100.0 * x / (1.0 + x)), T_p_out=float(T_p), T_wb_out=float(T_wb),
            E=float(inlet.q_d * (inlet.x_in - x)), Q_wall=float(Q_w),
            Q_seg=np.diff(sol.y[4]),
            water_error=float(abs(water_in - water_out) / water_in),
            energy_error=float(abs(energy_in - energy_out) / abs(energy_in)),
            n_rhs=int(sol.nfev))
        return (res, sol) if dense else res
