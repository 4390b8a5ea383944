"""Mixing chamber of the plant: two butterfly flaps in parallel ducts, a fan.

Physics (not the fitted laws (13)-(14) of the grey-box model; those are meant
to approximate this):

Flap in a round duct.  The opening ``a`` (%) is the flap's open-area
fraction, as a characterised positioner makes it (dampers run at low
openings are characterised so; with a butterfly disc the angle would be
``arccos(1 - alpha)``), plus a leakage gap::

    alpha(a) = leak + (1 - leak) a/100

The jet through the open area contracts (coefficient ``C_c``) and expands
again behind the flap (Borda-Carnot, a sharp-edged orifice of area ratio
``alpha``), which gives the loss coefficient, referred to the duct velocity,
and shifted so that a fully open flap has ``K_open``::

    K_flap(a) = K_open + (1/(C_c alpha) - 1)^2 - (1/C_c - 1)^2

(Idelchik's thin orifice: K ~ 4 at alpha = 0.5, ~100 at 0.14.)

Each branch ``i`` (hot gas, ambient air) with duct area ``A_i`` and a fixed
loss ``K_i0`` passes, under the suction ``dp_b`` of the chamber,
``m_i = A_i sqrt(2 rho_i dp_b / K_i)``, ``K_i = K_i0 + K_flap(a_i)``; so
``m_hot + m_amb = C sqrt(dp_b)`` with ``C = sum A_i sqrt(2 rho_i / K_i)``.
Densities are ideal-gas humid air, ``rho = p / (R_d (1 - W + W/0.621945) T_K)``.

Fan at the tube inlet at fixed speed: pressure rise proportional to the
density it draws (fan laws), ``dp_fan = (rho/rho_ref) p_fan0 (1 - (V/V_max)^2)``,
against the branches and the tube plus cyclones (``dp_sys = K_sys rho v^2/2``,
``v = V/A_tube``).  With ``m = rho V`` the circuit closes explicitly::

    V^2 = psi / (psi/V_max^2 + rho/C^2 + K_sys/(2 A_tube^2)),  psi = p_fan0/rho_ref

Mixing per kg of dry air (the textbook reading of (6): ``h = H(T, r)`` with
the mixing ratio ``r = W/(1-W)``, unlike the model's one-W form (5)); the hot
gas carries ``W_amb + dW_hot`` of water.  The fan's shaft power
``V dp_fan / eta_fan`` ends up as heat in the air, so the tube-inlet
temperature ``T_in`` is a few kelvin above the adiabatic mix ``T_mix``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mdfpyomo.plant.parameters import MixingParameters
from mdfpyomo.properties import EPSILON, T_ZERO, enthalpy

#: Gas constant of dry air, J/kg/K.
R_DRY = 287.055


@dataclass(frozen=True)
class MixResult:
    """Flows and state of the air entering the tube (SI; T in degC)."""

    F_hot: float   #: hot-gas mass flow, kg/s (humid)
    F_amb: float   #: ambient-air mass flow, kg/s (humid)
    F_in: float    #: humid-air flow into the tube, kg/s (what the Pitot tube sees)
    F_da: float    #: dry-air flow, kg/s
    r_in: float    #: mixing ratio at the tube inlet, kg water / kg dry air
    W_in: float    #: specific humidity at the tube inlet, kg/kg
    T_mix: float   #: adiabatic mixing temperature, degC
    T_in: float    #: tube-inlet temperature after the fan, degC
    V: float       #: volume flow through the fan, m^3/s
    dp_b: float    #: suction of the mixing chamber, Pa
    dp_fan: float  #: fan pressure rise, Pa
    P_fan: float   #: fan power into the air, kW


def flap_open_fraction(a: float, p: MixingParameters) -> float:
    """Open-area fraction ``alpha`` of a flap at opening ``a`` (% of open area)."""
    return p.leak + (1.0 - p.leak) * min(max(a, 0.0), 100.0) / 100.0


def flap_loss(a: float, p: MixingParameters) -> float:
    """Loss coefficient ``K_flap`` of a flap at opening ``a`` (%), on the duct velocity."""
    alpha = flap_open_fraction(a, p)
    return p.K_open + (1.0 / (p.C_c * alpha) - 1.0) ** 2 - (1.0 / p.C_c - 1.0) ** 2


def humid_density(T: float, W: float, p_atm: float) -> float:
    """Density of humid air, kg/m^3, at T (degC) and specific humidity W (kg/kg)."""
    return p_atm / (R_DRY * (1.0 - W + W / EPSILON) * (T + T_ZERO))


def temperature_from_enthalpy(h: float, r: float) -> float:
    """Invert (6) per kg dry air, ``h = 1.006 T + r (2490 + 1.86 T)``, for T (degC)."""
    return (h - 2490.0 * r) / (1.006 + 1.86 * r)


def mix(a_c: float, a_f: float, T_hot: float, T_amb: float, W_amb: float,
        p: MixingParameters, A_tube: float) -> MixResult:
    """Air flows and tube-inlet state for given flap positions.

    Parameters
    ----------
    a_c, a_f : actual positions of the hot-gas and ambient flaps, %.
    T_hot, T_amb : hot-gas and ambient temperatures, degC.
    W_amb : ambient specific humidity, kg/kg.
    p : mixing parameters.
    A_tube : tube cross-section, m^2 (for the system resistance).

    Returns
    -------
    MixResult
    """
    W_hot = W_amb + p.dW_hot
    rho_h = humid_density(T_hot, W_hot, p.p_atm)
    rho_a = humid_density(T_amb, W_amb, p.p_atm)
    A_h = 0.25 * math.pi * p.D_hot**2
    A_a = 0.25 * math.pi * p.D_amb**2
    C_h = A_h * math.sqrt(2.0 * rho_h / (p.K_hot0 + flap_loss(a_c, p)))
    C_a = A_a * math.sqrt(2.0 * rho_a / (p.K_amb0 + flap_loss(a_f, p)))
    # The split between the branches depends only on C_h/C_a, so the mixed
    # state (and the density the fan sees) is known before the flow is.
    x_h = C_h / (C_h + C_a)
    da_h, da_a = x_h * (1.0 - W_hot), (1.0 - x_h) * (1.0 - W_amb)
    da = da_h + da_a
    r_in = (x_h * W_hot + (1.0 - x_h) * W_amb) / da
    h_mix = (da_h * enthalpy(T_hot, W_hot / (1.0 - W_hot))
             + da_a * enthalpy(T_amb, W_amb / (1.0 - W_amb))) / da
    T_mix = temperature_from_enthalpy(h_mix, r_in)
    W_in = r_in / (1.0 + r_in)
    rho = humid_density(T_mix, W_in, p.p_atm)
    C = C_h + C_a
    psi = p.p_fan0 / p.rho_ref
    A_t = A_tube
    V = math.sqrt(psi / (psi / p.V_fan_max**2 + rho / C**2 + p.K_sys / (2.0 * A_t**2)))
    m = rho * V
    dp_fan = rho * psi * (1.0 - (V / p.V_fan_max) ** 2)
    P_fan = V * dp_fan / p.eta_fan / 1000.0
    F_da = m * da
    T_in = temperature_from_enthalpy(h_mix + P_fan / F_da, r_in)
    return MixResult(F_hot=m * x_h, F_amb=m * (1.0 - x_h), F_in=m, F_da=F_da, r_in=r_in,
                     W_in=W_in, T_mix=T_mix, T_in=T_in, V=V, dp_b=(m / C) ** 2,
                     dp_fan=dp_fan, P_fan=P_fan)
