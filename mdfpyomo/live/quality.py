"""What a read tag is worth: status code, source timestamp, NaN.

For each tag of a sample (one OPC UA read), the reason it cannot be used
as it is, or "":

========  ==================================================================
bad       the status code is not Good
stale     its source timestamp is older than the sample's (the ``sample``
          tag's) by more than half a sample: the value was not updated
nan       the value is NaN or not a number
========  ==================================================================

The staleness test applies to the measured outputs and inputs
(:data:`SAMPLED_TAGS`); a command or set point keeps the timestamp of its
last write.  A measured output that is ``bad`` or ``stale`` reaches the MHE as a
missing sample (None), a NaN as NaN, so that the MHE's screen
(:mod:`mdfpyomo.estimation.screening`, the same as in simulation) leaves it
out and names it; a frozen value passes here and is caught by the screen's
run-length test.  An input (flap position, measured disturbance, set point)
that cannot be used holds its last good value.
"""

from __future__ import annotations

import math

from mdfpyomo.live.tags import INPUT_TAGS, OUTPUT_TAGS

#: Tags renewed every sample, with a staleness test.
SAMPLED_TAGS = OUTPUT_TAGS + INPUT_TAGS


def tag_quality(dv, sample_stamp, period: float) -> str:
    """The reason a DataValue cannot be used ("", ``bad``, ``stale``, ``nan``).

    Parameters
    ----------
    dv : the tag's ``asyncua.ua.DataValue``.
    sample_stamp : the sample tag's source timestamp (datetime), or None
        for a tag that is not renewed every sample (a command, a set point
        held by the DCS): no staleness test.
    period : wall time of one sample, s.
    """
    status = dv.StatusCode
    if status is not None and not status.is_good():
        return "bad"
    stamp = dv.SourceTimestamp
    if sample_stamp is not None and stamp is not None:
        if (sample_stamp - stamp).total_seconds() > 0.5 * period:
            return "stale"
    v = dv.Value.Value if dv.Value is not None else None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return "nan" if isinstance(v, float) or v is None else ""
    return ""


def screen_values(values: dict, quality: dict, last_good: dict) -> tuple[dict, dict]:
    """Measured outputs for the MHE and held inputs, from raw values and their quality.

    Parameters
    ----------
    values : tag name -> raw value.
    quality : tag name -> reason from :func:`tag_quality`.
    last_good : tag name -> last usable value (updated in place).

    Returns
    -------
    (outputs, held): ``outputs`` maps X_f, T_in, T_out, F_in to the value,
    NaN or None (module docstring); ``held`` maps every other numeric tag to
    its value or its last good one (None if it never had one).
    """
    outputs, held = {}, {}
    for name, v in values.items():
        q = quality.get(name, "")
        if name in OUTPUT_TAGS:
            outputs[name] = (float(v) if not q else
                             (math.nan if q == "nan" else None))
            if not q:
                last_good[name] = float(v)
            continue
        if not q and isinstance(v, (int, float)) and not isinstance(v, bool):
            last_good[name] = float(v)
        held[name] = last_good.get(name)
    return outputs, held
