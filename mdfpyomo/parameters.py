"""Typed, frozen parameter sets of the grey-box dryer model, loaded from TOML.

Three groups, each a frozen dataclass whose fields carry ``units`` and ``doc``
metadata:

- :class:`DryerParameters` -- constants of equations (4)-(16) of the paper;
- :class:`OperatingPoint` -- nominal inputs, disturbances and set point;
- :class:`StictionParameters` -- the controller's belief about its flaps:
  the band f_s of model (1).  This is the one home of f_s on the
  controller's side: ``fit`` and ``stiction`` write it, every flap link
  reads it, ``loop --set f_s=...`` overrides it.  The plant's true f_s is
  a plant parameter (data/parameters/plant.toml), never read from here.

Every name is unique across the groups, so ``--set NAME=VALUE`` on the
command line and :func:`with_overrides` need no section prefix.  The nominal
file is ``data/parameters/nominal.toml``; each of its values carries a
comment with its source or reasoning.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from mdfpyomo.atomic import write_text


#: The repository's data/ folder.
DATA_DIR = Path(__file__).resolve().parents[1] / "data"
#: The controller's parameters when none are given (``loop`` and ``study``
#: alike): the fit of the PDE plant's step log (docs/estimation.md).
DEFAULT_CONTROLLER_PARAMS = DATA_DIR / "parameters" / "fitted_pde.toml"


class ParameterError(ValueError):
    """A parameter name or value that cannot be used; the message is one line."""


def _p(units: str, doc: str, positive: bool = True):
    return field(metadata={"units": units, "doc": doc,
                           "kind": "positive" if positive else "any"})


@dataclass(frozen=True)
class DryerParameters:
    """Constants of the grey-box dryer model, paper eqs. (4)-(16)."""

    K_f: float = _p("kg/s", "saturation air flow of the flap law (13)")
    K_T: float = _p("1", "hot/ambient flow ratio coefficient of (14)")
    gamma1: float = _p("1", "humidity-law coefficient of (15)-(16)")
    tau: float = _p("s", "cyclone time constant of (12)")
    t_d: float = _p("s", "measurement delay of X_f in (12)")
    U: float = _p("W/m^2/K", "air-to-tube convection coefficient of (9)")
    A: float = _p("m^2", "inner exchange surface of the tube, (9)")
    A_e: float = _p("m^2", "outer surface of the insulation, (10)-(11)")
    m_t: float = _p("kg", "mass of the steel tube, (10)")
    C_pt: float = _p("kJ/kg/K", "specific heat of steel, (10)")
    m_w: float = _p("kg", "mass of the mineral-wool covering, (10)")
    C_pl: float = _p("kJ/kg/K", "specific heat of mineral wool, (10)")
    k: float = _p("W/m/K", "overall conductivity of tube wall plus wool, (10)-(11)")
    e_t: float = _p("m", "steel wall thickness, (10)-(11)")
    e_w: float = _p("m", "mineral-wool thickness, (10)-(11)")
    U_e: float = _p("W/m^2/K", "outer (laminar) convection coefficient, (11)")
    C_pw: float = _p("kJ/kg/K", "specific heat of liquid water, (8)")
    C_pf: float = _p("kJ/kg/K", "specific heat of dry wood, (8)")
    T_fin: float = _p("degC", "fibre inlet temperature, (8)")
    dT_scale: float = _p("K", "scale of the wet-bulb depression in (15)")
    p_atm: float = _p("Pa", "dryer pressure (psychrometrics)")


@dataclass(frozen=True)
class OperatingPoint:
    """Nominal inputs, measured disturbances, X0 and the set point."""

    a_c: float = _p("%", "hot-gas flap opening")
    a_f: float = _p("%", "ambient-air flap opening")
    q_f: float = _p("t/h", "wet fibre flow into the tube")
    T_amb: float = _p("degC", "ambient air temperature", positive=False)
    W_amb: float = _p("kg/kg", "ambient specific humidity (the paper's W)")
    T_hot: float = _p("degC", "hot-gas temperature from heat recovery")
    X0: float = _p("%", "inlet fibre moisture, wet basis")
    X_fR: float = _p("%", "set point of the dry-fibre moisture X_f, wet basis")


@dataclass(frozen=True)
class StictionParameters:
    """What the controller assumes about its flaps' stiction, model (1)."""

    f_s: float = field(metadata={
        "units": "%", "kind": "nonneg",
        "doc": "stiction band of model (1): a flap moves only when the command leaves its "
               "position by more than f_s"})


@dataclass(frozen=True)
class Parameters:
    """The whole parameter set: model constants, the operating point and f_s."""

    dryer: DryerParameters
    operating: OperatingPoint
    stiction: StictionParameters = StictionParameters(f_s=0.5)

    def get(self, name: str) -> float:
        """Value of the parameter ``name`` in whichever group holds it."""
        return getattr(self._group_of(name), name)

    def _group_of(self, name: str):
        for group in (self.dryer, self.operating, self.stiction):
            if name in field_names(type(group)):
                return group
        raise ParameterError(
            f"unknown parameter {name!r}; known: {', '.join(parameter_names())}")


_GROUPS = {"dryer": DryerParameters, "operating": OperatingPoint,
           "stiction": StictionParameters}


def field_names(cls) -> list[str]:
    """Field names of a parameter dataclass, in declaration order."""
    return [f.name for f in dataclasses.fields(cls)]


def parameter_names() -> list[str]:
    """All parameter names, in file order."""
    return [n for cls in _GROUPS.values() for n in field_names(cls)]


def parameter_units(name: str) -> str:
    """Units string of the parameter ``name``."""
    for cls in _GROUPS.values():
        for f in dataclasses.fields(cls):
            if f.name == name:
                return f.metadata["units"]
    raise ParameterError(f"unknown parameter {name!r}")


#: What each ``kind`` of field metadata admits, and how the error says it.
_KINDS = {
    "positive": (lambda v: v > 0, "positive"),
    "nonneg": (lambda v: v >= 0, "zero or positive"),
    "fraction": (lambda v: 0 < v < 1, "strictly between 0 and 1"),
    "int": (lambda v: v >= 1 and v == int(v), "a whole number >= 1"),
    "any": (lambda v: True, "finite"),
}


def check_value(cls, name: str, value, error=None, label: str = "parameter") -> float:
    """A field's value as a float, checked against its ``kind`` metadata.

    Parameters
    ----------
    cls : the dataclass holding field ``name``.
    value : number or numeric string.
    error : exception class to raise (default :class:`ParameterError`).
    label : how the message names the value ("parameter", "plant parameter").
    """
    error = error or ParameterError
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise error(f"{label} {name!r}: {value!r} is not a number") from None
    if not math.isfinite(v):
        raise error(f"{label} {name!r}: {value!r} is not finite")
    ok, need = _KINDS[f.metadata["kind"]]
    if not ok(v):
        raise error(f"{label} {name!r} must be {need} ({f.metadata['units']}), got {v:g}")
    return v


def build_group(cls, table: dict, source: str, group: str, error=None,
                label: str = "parameter"):
    """Build dataclass ``cls`` from a TOML table, every field present and valid."""
    error = error or ParameterError
    unknown = sorted(set(table) - set(field_names(cls)))
    if unknown:
        raise error(f"{source}: unknown {label} {unknown[0]!r} in [{group}]")
    missing = [n for n in field_names(cls) if n not in table]
    if missing:
        raise error(f"{source}: missing {label} {missing[0]!r} in [{group}]")
    return cls(**{n: check_value(cls, n, table[n], error, label) for n in field_names(cls)})


def nominal_path() -> Path:
    """Path of the nominal parameter file in the repository's data/ folder.

    The package is installed in editable mode (``make``), so data/ sits
    beside it.
    """
    return DATA_DIR / "parameters" / "nominal.toml"


def load_parameters(path: str | Path | None = None) -> Parameters:
    """Load a parameter file.

    Parameters
    ----------
    path : str or Path, optional
        A TOML file with tables ``[dryer]`` and ``[operating]``.  A file may
        hold only some values (e.g. a fit's output): those missing are taken
        from the nominal file.

    Returns
    -------
    Parameters
    """
    nominal = read_toml(nominal_path())
    if path is None:
        data = nominal
    else:
        data = read_toml(Path(path))
        for key in data:
            if key not in _GROUPS:
                raise ParameterError(f"{path}: unknown table [{key}]")
        data = {g: {**nominal.get(g, {}), **data.get(g, {})} for g in _GROUPS}
    src = str(path or nominal_path())
    return Parameters(**{g: build_group(cls, data.get(g, {}), src, g)
                         for g, cls in _GROUPS.items()})


def read_toml(path: Path, error=None, what: str = "parameter file") -> dict:
    """Read a TOML file; a missing or malformed file is a one-line ``error``."""
    error = error or ParameterError
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML ({exc})") from None
    except UnicodeDecodeError:
        raise error(f"{path}: not valid TOML (not UTF-8 text)") from None



def with_overrides(params: Parameters, overrides: dict[str, float]) -> Parameters:
    """Return a copy of ``params`` with some values replaced.

    Raises
    ------
    ParameterError
        For an unknown name or a value that is not a (valid) number.
    """
    groups = {g: getattr(params, g) for g in _GROUPS}
    for name, value in overrides.items():
        g = next(g for g, cls in _GROUPS.items() if name in field_names(cls)) \
            if name in parameter_names() else params._group_of(name)
        groups[g] = dataclasses.replace(groups[g], **{name: check_value(_GROUPS[g], name, value)})
    return Parameters(**groups)


def parse_assignment(text: str, option: str = "--set") -> tuple[str, float]:
    """Parse ``NAME=VALUE`` as given to ``option``; checks name and value."""
    if "=" not in text:
        raise ParameterError(f"{option} {text!r}: expected NAME=VALUE")
    name, _, value = text.partition("=")
    name = name.strip()
    for cls in _GROUPS.values():
        if name in field_names(cls):
            return name, check_value(cls, name, value.strip())
    raise ParameterError(
        f"{option} {text!r}: unknown parameter {name!r}; known: {', '.join(parameter_names())}")


def write_parameters_toml(values: dict[str, float], path: str | Path,
                          header: str = "") -> None:
    """Write parameter values as a TOML file that :func:`load_parameters` reads.

    Parameters
    ----------
    values : mapping NAME -> value; names from any group.
    path : output file.
    header : comment lines written at the top.
    """
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    for group, cls in _GROUPS.items():
        names = [n for n in field_names(cls) if n in values]
        if names:
            lines.append(f"[{group}]")
            lines += [f"{n} = {float(values[n])!r}  # {parameter_units(n)}" for n in names]
    unknown = set(values) - set(parameter_names())
    if unknown:
        raise ParameterError(f"unknown parameter {sorted(unknown)[0]!r}")
    write_text(path, "\n".join(lines) + "\n")
