"""Typed, frozen parameter sets of the independent PDE plant, loaded from TOML.

The plant has its own physical parameters (``data/parameters/plant.toml``),
distinct from the grey-box model's (``data/parameters/nominal.toml``); only the
operating point (nominal flaps, disturbances, set point) is shared, and that
comes from :func:`mdfpyomo.parameters.load_parameters`.

Groups (one frozen dataclass per plant part, one TOML table each):

=================  ============  ==============================================
dataclass          TOML table    used by
=================  ============  ==============================================
MixingParameters   [mixing]      :mod:`mdfpyomo.plant.mixing` (flaps, fan)
TubeParameters     [tube]        :mod:`mdfpyomo.plant.tube` (eq. (25) along l)
WallParameters     [wall]        :mod:`mdfpyomo.plant.wall`
CycloneParameters  [cyclone]     :mod:`mdfpyomo.plant.cyclone`
ActuatorParameters [actuators]   :mod:`mdfpyomo.plant.actuators`
SensorParameters   [sensors]     :mod:`mdfpyomo.plant.sensors`
ScenarioParameters [scenario]    :mod:`mdfpyomo.plant.disturbances`
=================  ============  ==============================================

Every name is unique across the groups, so ``--set NAME=VALUE`` needs no
prefix.  Values are SI unless the field's ``units`` metadata says otherwise
(temperatures in degC, flap openings in %, humidities of the fibre in %).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from mdfpyomo.parameters import (DATA_DIR, ParameterError, build_group, check_value,
                                 field_names, read_toml)


class PlantParameterError(ParameterError):
    """A plant parameter name or value that cannot be used (one-line message).

    A subclass of :class:`mdfpyomo.parameters.ParameterError`, itself a
    ``ValueError``, so the CLI's handler turns it into exit code 2.
    """


def _p(units: str, doc: str, kind: str = "positive"):
    # kind: "positive" (> 0), "nonneg" (>= 0), "fraction" (0 < v < 1),
    # "any" (finite), "int" (positive whole number)
    return field(metadata={"units": units, "doc": doc, "kind": kind})


@dataclass(frozen=True)
class MixingParameters:
    """Mixing chamber: two flapped ducts in parallel, a fan, the tube's resistance."""

    D_hot: float = _p("m", "diameter of the hot-gas duct at its flap")
    D_amb: float = _p("m", "diameter of the ambient-air duct at its flap")
    K_hot0: float = _p("1", "fixed loss coefficient of the hot-gas path (exchanger, bends)")
    K_amb0: float = _p("1", "fixed loss coefficient of the ambient path (louvre, filter)")
    C_c: float = _p("1", "contraction coefficient of the jet behind a part-open flap",
                    "fraction")
    K_open: float = _p("1", "loss coefficient of a fully open flap (disc blockage)", "nonneg")
    leak: float = _p("1", "open-area fraction of a shut flap (gap round the disc)", "fraction")
    dW_hot: float = _p("kg/kg", "water added to the hot gas by combustion (over W_amb)",
                       "nonneg")
    p_fan0: float = _p("Pa", "fan shut-off pressure at the reference density rho_ref")
    rho_ref: float = _p("kg/m^3", "reference density of the fan curve")
    V_fan_max: float = _p("m^3/s", "fan free-delivery volume flow")
    eta_fan: float = _p("1", "fan efficiency; its shaft power ends up as heat in the air",
                        "fraction")
    K_sys: float = _p("1", "loss coefficient of tube and cyclones, on the tube velocity")
    p_atm: float = _p("Pa", "pressure in the dryer (psychrometrics, densities)")


@dataclass(frozen=True)
class TubeParameters:
    """Drying tube: air and fibre along l, eq. (25)."""

    L: float = _p("m", "tube length")
    D: float = _p("m", "tube inner diameter")
    U_i: float = _p("W/m^2/K", "air-to-wall convection coefficient at F_ref")
    F_ref: float = _p("kg/s", "dry-air flow at which U_i holds (U_i ~ F^0.8)")
    L_f: float = _p("m", "fibre length L_f of (25)")
    d_f: float = _p("m", "fibre diameter d_f of (25) (nominal; a disturbance)")
    U_p: float = _p("W/m^2/K", "air-to-fibre heat-transfer coefficient U of (25)")
    eps_p: float = _p("1", "exposed fraction of the fibre surface (fibres fly in flocs)",
                      "fraction")
    rho_p: float = _p("kg/m^3", "dry-wood mass per fibre volume")
    slip: float = _p("1", "fibre velocity over air velocity", "fraction")
    x_cr: float = _p("kg/kg", "critical moisture, dry basis: below it the rate falls")
    n_fall: float = _p("1", "exponent of the falling-rate law")
    T_fin: float = _p("degC", "fibre temperature at the tube inlet")
    C_pf: float = _p("kJ/kg/K", "specific heat of dry wood")
    C_pw: float = _p("kJ/kg/K", "specific heat of liquid water")
    rtol: float = _p("1", "relative tolerance of the integration along l")


@dataclass(frozen=True)
class WallParameters:
    """Tube wall: steel and mineral wool in segments along l."""

    n_seg: float = _p("1", "number of wall segments along the tube", "int")
    e_t: float = _p("m", "steel wall thickness")
    rho_t: float = _p("kg/m^3", "steel density")
    C_pt: float = _p("kJ/kg/K", "specific heat of steel")
    e_w: float = _p("m", "mineral-wool thickness")
    rho_w: float = _p("kg/m^3", "mineral-wool density")
    C_pl: float = _p("kJ/kg/K", "specific heat of mineral wool")
    k_w: float = _p("W/m/K", "conductivity of mineral wool")
    U_e: float = _p("W/m^2/K", "outer natural-convection coefficient")


@dataclass(frozen=True)
class CycloneParameters:
    """Cyclone stage and the X_f sensor behind it."""

    t_d: float = _p("s", "transport delay to the X_f sensor (a multiple of 5 s)")
    tau_c: float = _p("s", "first-order lag of the cyclone stage")


@dataclass(frozen=True)
class ActuatorParameters:
    """Flap actuators."""

    f_s: float = _p("%", "stick-slip band of model (1)")
    S: float = _p("%", "Kano model: deadband plus stickband", "nonneg")
    J: float = _p("%", "Kano model: slip jump", "nonneg")
    a_min: float = _p("%", "lowest flap position", "nonneg")
    a_max: float = _p("%", "highest flap position")


@dataclass(frozen=True)
class SensorParameters:
    """Standard deviations of the white measurement noise (``noise=True``)."""

    sd_T_in: float = _p("K", "noise on T_in", "nonneg")
    sd_T_out: float = _p("K", "noise on T_out", "nonneg")
    sd_F_in: float = _p("kg/s", "noise on F_in (Pitot tube)", "nonneg")
    sd_X_f: float = _p("%", "noise on X_f", "nonneg")
    sd_T_hot: float = _p("K", "noise on T_hot", "nonneg")
    sd_T_amb: float = _p("K", "noise on T_amb", "nonneg")
    sd_W_amb: float = _p("kg/kg", "noise on W_amb", "nonneg")
    sd_q_f: float = _p("t/h", "noise on q_f", "nonneg")


@dataclass(frozen=True)
class ScenarioParameters:
    """The step test and the noise test (docs/design.md §1, paper section IV)."""

    step_X_fR: float = _p("%", "set-point step of X_fR", "any")
    step_T_hot: float = _p("K", "step of T_hot", "any")
    step_q_f: float = _p("t/h", "step of q_f", "any")
    step_X0: float = _p("%", "step of X0, points", "any")
    step_d_f: float = _p("1", "relative step of d_f", "any")
    t_first: float = _p("s", "time of the first step", "nonneg")
    t_every: float = _p("s", "time between steps")
    t_end: float = _p("s", "end of the test")
    step_jitter: float = _p("s", "step test with a seed >= 1: each step time moves by a "
                            "whole number of samples in [-step_jitter, step_jitter]", "nonneg")
    noise_dX_fR: float = _p("%", "noise test: constant set point above X_fR, points", "any")
    sd_T_hot_proc: float = _p("K", "noise test: std of the T_hot process", "nonneg")
    tc_T_hot_proc: float = _p("s", "noise test: correlation time of T_hot")
    sd_q_f_proc: float = _p("t/h", "noise test: std of the q_f process", "nonneg")
    tc_q_f_proc: float = _p("s", "noise test: correlation time of q_f")
    sd_X0_proc: float = _p("%", "noise test: std of the X0 process", "nonneg")
    tc_X0_proc: float = _p("s", "noise test: correlation time of X0")
    sd_d_f_proc: float = _p("1", "noise test: relative std of the d_f process", "nonneg")
    tc_d_f_proc: float = _p("s", "noise test: correlation time of d_f")
    sd_T_amb_proc: float = _p("K", "noise test: std of the T_amb process", "nonneg")
    tc_T_amb_proc: float = _p("s", "noise test: correlation time of T_amb")
    sd_W_amb_proc: float = _p("kg/kg", "noise test: std of the W_amb process", "nonneg")
    tc_W_amb_proc: float = _p("s", "noise test: correlation time of W_amb")
    sd_X_proc: float = _p("%", "noise test: std of the process noise on X before the cyclone",
                          "nonneg")
    tc_X_proc: float = _p("s", "noise test: correlation time of that noise")


_GROUPS = {
    "mixing": MixingParameters, "tube": TubeParameters, "wall": WallParameters,
    "cyclone": CycloneParameters, "actuators": ActuatorParameters,
    "sensors": SensorParameters, "scenario": ScenarioParameters,
}


@dataclass(frozen=True)
class PlantParameters:
    """The whole plant parameter set, one attribute per group."""

    mixing: MixingParameters
    tube: TubeParameters
    wall: WallParameters
    cyclone: CycloneParameters
    actuators: ActuatorParameters
    sensors: SensorParameters
    scenario: ScenarioParameters

    def get(self, name: str) -> float:
        """Value of the parameter ``name`` in whichever group holds it."""
        return getattr(getattr(self, _group_of(name)), name)


def plant_parameter_names() -> list[str]:
    """All plant parameter names, in file order."""
    return [n for cls in _GROUPS.values() for n in field_names(cls)]


def _group_of(name: str) -> str:
    for group, cls in _GROUPS.items():
        if name in field_names(cls):
            return group
    raise PlantParameterError(
        f"unknown plant parameter {name!r}; known: {', '.join(plant_parameter_names())}")


def plant_parameter_units(name: str) -> str:
    """Units string of the plant parameter ``name``."""
    cls = _GROUPS[_group_of(name)]
    return next(f for f in dataclasses.fields(cls) if f.name == name).metadata["units"]


def _check_value(cls, name: str, value) -> float:
    return check_value(cls, name, value, PlantParameterError, "plant parameter")


def plant_path() -> Path:
    """Path of the plant parameter file ``data/parameters/plant.toml``."""
    return DATA_DIR / "parameters" / "plant.toml"


def load_plant_parameters(path: str | Path | None = None) -> PlantParameters:
    """Load the plant parameters.

    Parameters
    ----------
    path : str or Path, optional
        TOML file with the tables of :data:`_GROUPS`; default
        ``data/parameters/plant.toml``.  Every value must be present.

    Raises
    ------
    PlantParameterError
        Unknown table or name, missing name, bad value.
    """
    path = Path(path) if path is not None else plant_path()
    data = read_toml(path, PlantParameterError, "plant parameter file")
    for key in data:
        if key not in _GROUPS:
            raise PlantParameterError(f"{path}: unknown table [{key}]")
    groups = {group: build_group(cls, data.get(group, {}), str(path), group,
                                 PlantParameterError, "plant parameter")
              for group, cls in _GROUPS.items()}
    return _validated(PlantParameters(**groups))


def _validated(p: PlantParameters) -> PlantParameters:
    """Checks that involve more than one value."""
    n_delay = p.cyclone.t_d / 5.0
    if abs(n_delay - round(n_delay)) > 1e-9:
        raise PlantParameterError(
            f"plant parameter 't_d' must be a multiple of the 5 s sample, got {p.cyclone.t_d:g}")
    if p.actuators.a_max <= p.actuators.a_min:
        raise PlantParameterError("plant parameters 'a_min' < 'a_max' required, got "
                                  f"{p.actuators.a_min:g} and {p.actuators.a_max:g}")
    if p.actuators.a_max > 100.0:
        raise PlantParameterError(f"plant parameter 'a_max' must be <= 100 %, "
                                  f"got {p.actuators.a_max:g}")
    return p


def with_plant_overrides(params: PlantParameters, overrides: dict) -> PlantParameters:
    """Return a copy of ``params`` with some values replaced.

    Parameters
    ----------
    overrides : mapping NAME -> value (number or numeric string, as from
        ``--set NAME=VALUE``).

    Raises
    ------
    PlantParameterError
        For an unknown name or a bad value; the message names it.
    """
    groups = {g: getattr(params, g) for g in _GROUPS}
    for name, value in overrides.items():
        group = _group_of(str(name))
        v = _check_value(_GROUPS[group], name, value)
        groups[group] = dataclasses.replace(groups[group], **{name: v})
    return _validated(PlantParameters(**groups))
