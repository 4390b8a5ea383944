"""Settings of the compensation methods: one frozen config, read from TOML and ``--set``.

The file (default ``data/parameters/compensation.toml``) has one table
``[compensation]`` with flat names: ``K``, ``tau``, ``reset_tol`` of the
windup (18)-(21), ``mu``, ``tau1``, ``tau2``, ``eps``, ``origin`` of the
deadband penalty (22)-(24).  A bad name or value is one line naming it
(:class:`mdfpyomo.parameters.ParameterError`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from mdfpyomo.parameters import DATA_DIR, ParameterError, read_toml
from mdfpyomo.stiction.deadband import ORIGINS, DeadbandConfig
from mdfpyomo.stiction.windup import WindupConfig

COMPENSATION_TOML = DATA_DIR / "parameters" / "compensation.toml"
#: The settings on a process model other than the dryer (docs/own-process.md).
PROCESS_COMPENSATION_TOML = DATA_DIR / "parameters" / "compensation_process.toml"

#: name -> (group, admissible range as (lo, hi, lo_open), or the admissible words).
_RANGES = {
    "K": ("windup", (0.0, 1.0, True)),
    "tau": ("windup", (0.0, math.inf, True)),
    "reset_tol": ("windup", (0.0, math.inf, False)),
    "mu": ("deadband", (0.0, math.inf, True)),
    "tau1": ("deadband", (0.0, math.inf, True)),
    "tau2": ("deadband", (0.0, math.inf, True)),
    "eps": ("deadband", (0.0, math.inf, True)),
    "origin": ("deadband", ORIGINS),
}
SETTING_NAMES = tuple(_RANGES)


@dataclass(frozen=True)
class CompensationConfig:
    """The settings of every compensation method; each method's link reads its own.

    Which method runs is the loop's choice (:mod:`mdfpyomo.loop.methods`),
    not part of the settings.

    Attributes
    ----------
    windup : K, tau and reset_tol of (18)-(21).
    deadband : mu, tau1, tau2, eps of (23) and the origin of its du(0).
    """

    windup: WindupConfig = field(default_factory=WindupConfig)
    deadband: DeadbandConfig = field(default_factory=DeadbandConfig)


def check_setting(name: str, value, where: str) -> float | str:
    """A setting's value as float (or word), or a one-line ParameterError naming ``where``."""
    if name not in _RANGES:
        raise ParameterError(f"{where}: unknown compensation setting {name!r}; "
                             f"known: {', '.join(SETTING_NAMES)}")
    if isinstance(_RANGES[name][1][0], str):
        words = _RANGES[name][1]
        if value not in words:
            raise ParameterError(f"{where}: {name} = {value!r}; use {' or '.join(words)}")
        return value
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{where}: {name} = {value!r} is not a number") from None
    lo, hi, lo_open = _RANGES[name][1]
    if not math.isfinite(v) or v < lo or (lo_open and v == lo) or v > hi:
        rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
        raise ParameterError(f"{where}: {name} = {v:g} is outside {rng}")
    return v


def load_compensation(path: str | Path | None = None,
                      overrides: dict | None = None) -> CompensationConfig:
    """Settings from ``path`` (default the project's file), then ``overrides`` (name -> text).

    Raises
    ------
    ParameterError
        For a missing file, bad TOML, an unknown name or a bad value.
    """
    path = Path(path or COMPENSATION_TOML)
    data = read_toml(path, what="compensation file")
    extra = set(data) - {"compensation"}
    if extra:
        raise ParameterError(f"{path}: unknown table [{sorted(extra)[0]}]; use [compensation]")
    values = {n: check_setting(n, v, str(path)) for n, v in data.get("compensation", {}).items()}
    for n, v in (overrides or {}).items():
        values[n] = check_setting(n, v, f"--set {n}={v}")
    groups = {"windup": WindupConfig(), "deadband": DeadbandConfig()}
    for n, v in values.items():
        g = _RANGES[n][0]
        groups[g] = dataclasses.replace(groups[g], **{n: v})
    return CompensationConfig(**groups)


#: The band the settings' numbers are written for: the dryer's f_s, %.
REFERENCE_BAND = 0.5


def scaled_to_band(cfg: CompensationConfig, f_s: float,
                   reference: float = REFERENCE_BAND) -> CompensationConfig:
    """The same settings for a band ``f_s`` instead of ``reference`` (any model's units).

    The windup's and the deadband penalty's shapes are written in %, for the
    dryer's f_s = 0.5 %.  With s = f_s / reference, a move du on the new band
    costs what du / s costs on the reference band: eta's sharpness tau scales
    by 1/s, the penalty's eps and height mu by s^2 (mu is compared with
    w_u du^2 in (24)), tau1 and tau2 by 1/s^2; K and the origin are unitless.
    ``f_s = reference`` returns ``cfg`` itself; ``f_s <= 0`` too (no band).
    """
    if f_s <= 0 or f_s == reference:
        return cfg
    s = f_s / reference
    w, d = cfg.windup, cfg.deadband
    return CompensationConfig(
        windup=dataclasses.replace(w, tau=w.tau / s),
        deadband=dataclasses.replace(d, mu=d.mu * s ** 2, eps=d.eps * s ** 2,
                                     tau1=d.tau1 / s ** 2, tau2=d.tau2 / s ** 2))
