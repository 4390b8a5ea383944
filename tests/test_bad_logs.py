"""A set of bad logs through the real ``mdfpyomo fit`` command.

Each bad log is made in tmp_path from one good log that the real
``mdfpyomo simulate`` wrote (grey-box model, PRBS flaps, sensor noise), with
one defect.  Each must give a non-zero exit and exactly one line on stderr,
naming the file, with no traceback and no fit report.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

#: defect -> what the one line must contain besides the file name
EXPECT = {
    "missing_column": "missing column 'F_in'",
    "misnamed_column": "rename it to 'X_f'",
    "repeated_column": "column 'T_in', header",
    "repeated_column_last": "appears twice",
    "empty_file": "not a readable CSV",
    "header_only": "no rows",
    "binary": "",
    "non_numeric": "column 'T_out', row 5",
    "percent_sign": "column 'X_f', row 1",
    "infinite": "not finite",
    "blank_value": "column 'T_out', row 5",
    "blank_column": "holds no values",
    "duplicated_time": "duplicated time",
    "decreasing_time": "time decreases",
    "uneven_sampling": "uneven sampling",
    "missing_rows": "samples missing",
    "timestamps": "column 'time_s', row 1",
    "too_short": "only 5 samples",
    "ragged_row": "not a readable CSV",
    "semicolons": "missing column",
    "flap_above_100": "column 'a_f_pos', row 7",
    "flaps_as_fractions": "look like fractions",
    "moisture_as_fraction": "column 'X_f'",
    "inlet_degF": "column 'T_in'",
    "outlet_degF": "column 'T_out'",
    "hot_gas_degF": "column 'T_hot'",
    "all_temperatures_degF": "degF",
    "inlet_degF_from_row_60": "column 'T_in', row 60",
    "ambient_kelvin": "kelvin",
    "humidity_g_per_kg": "kg/kg",
    "negative_fibre_flow": "column 'q_f', row 13",
    "fibre_flow_kg_per_h": "column 'q_f'",
    "air_flow_kg_per_h": "column 'F_in'",
    "outlet_above_inlet": "column 'T_out', row 1",
    "folder": "folder",
    "no_such_file": "no such log file",
    "flaps_never_move": "not identifiable",
}


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    path = tmp_path_factory.mktemp("good") / "good.csv"
    r = _run("simulate", "--plant", "model", "--excitation", "prbs", "--duration", "600",
             "--seed", "1", "--noise", "--out", str(path))
    assert r.returncode == 0, r.stderr
    return path


def _run(*args):
    return subprocess.run([sys.executable, "-m", "mdfpyomo.cli", *args],
                          capture_output=True, text=True, timeout=600)


def _make(defect: str, good_path, tmp_path):
    """Write the bad log for ``defect``; returns its path."""
    text = good_path.read_text()
    header, body = text.split("\n", 1)
    df = pd.read_csv(good_path)
    path = tmp_path / f"{defect}.csv"
    csv = dict(index=False, float_format="%.10g")
    obj = df.astype(object)
    if defect == "missing_column":
        df.drop(columns=["F_in"]).to_csv(path, **csv)
    elif defect == "misnamed_column":
        df.rename(columns={"X_f": "Xf"}).to_csv(path, **csv)
    elif defect == "repeated_column":
        path.write_text(header.replace("X_true", "T_in") + "\n" + body)
    elif defect == "repeated_column_last":
        path.write_text(header + ",X_f\n" + "\n".join(
            line + ",1" for line in body.strip().split("\n")) + "\n")
    elif defect == "empty_file":
        path.write_text("")
    elif defect == "header_only":
        path.write_text(header + "\n")
    elif defect == "binary":
        path.write_bytes(bytes(range(256)) * 8)
    elif defect == "non_numeric":
        obj.loc[4, "T_out"] = "n/a?"
        obj.to_csv(path, index=False)
    elif defect == "percent_sign":
        obj["X_f"] = [f"{v:.3f}%" for v in df["X_f"]]
        obj.to_csv(path, index=False)
    elif defect == "infinite":
        obj.loc[7, "F_in"] = "inf"
        obj.to_csv(path, index=False)
    elif defect == "blank_value":
        obj.loc[4, "T_out"] = ""
        obj.to_csv(path, index=False)
    elif defect == "blank_column":
        obj["T_hot"] = ""
        obj.to_csv(path, index=False)
    elif defect == "duplicated_time":
        df.loc[9, "time_s"] = df.loc[8, "time_s"]
        df.to_csv(path, **csv)
    elif defect == "decreasing_time":
        df.loc[9, "time_s"] = 0.0
        df.to_csv(path, **csv)
    elif defect == "uneven_sampling":
        df.loc[9:, "time_s"] += 2.0
        df.to_csv(path, **csv)
    elif defect == "missing_rows":
        df.drop(index=[20, 21, 22]).to_csv(path, **csv)
    elif defect == "timestamps":
        obj["time_s"] = pd.Timestamp("2026-01-05 06:00") + pd.to_timedelta(df["time_s"], "s")
        obj.to_csv(path, index=False)
    elif defect == "too_short":
        df.head(5).to_csv(path, **csv)
    elif defect == "ragged_row":
        lines = text.strip().split("\n")
        lines[6] += ",1,2,3"
        path.write_text("\n".join(lines) + "\n")
    elif defect == "semicolons":
        df.to_csv(path, sep=";", decimal=",", index=False)
    elif defect == "flap_above_100":
        df.loc[6, "a_f_pos"] = 104.0
        df.to_csv(path, **csv)
    elif defect == "flaps_as_fractions":
        for c in ("a_c_cmd", "a_f_cmd", "a_c_pos", "a_f_pos"):
            df[c] /= 100.0
        df.to_csv(path, **csv)
    elif defect == "moisture_as_fraction":
        df["X_f"] /= 100.0
        df.to_csv(path, **csv)
    elif defect in ("inlet_degF", "outlet_degF", "hot_gas_degF"):
        col = {"inlet_degF": "T_in", "outlet_degF": "T_out", "hot_gas_degF": "T_hot"}[defect]
        df[col] = df[col] * 1.8 + 32.0
        df.to_csv(path, **csv)
    elif defect == "all_temperatures_degF":
        for c in ("T_amb", "T_hot", "T_in", "T_out"):
            df[c] = df[c] * 1.8 + 32.0
        df.to_csv(path, **csv)
    elif defect == "inlet_degF_from_row_60":
        df.loc[59:, "T_in"] = df.loc[59:, "T_in"] * 1.8 + 32.0
        df.to_csv(path, **csv)
    elif defect == "ambient_kelvin":
        df["T_amb"] += 273.15
        df.to_csv(path, **csv)
    elif defect == "humidity_g_per_kg":
        df["W_amb"] *= 1000.0
        df.to_csv(path, **csv)
    elif defect == "negative_fibre_flow":
        df.loc[12, "q_f"] = -1.0
        df.to_csv(path, **csv)
    elif defect == "fibre_flow_kg_per_h":
        df["q_f"] *= 1000.0
        df.to_csv(path, **csv)
    elif defect == "air_flow_kg_per_h":
        df["F_in"] *= 3600.0
        df.to_csv(path, **csv)
    elif defect == "outlet_above_inlet":
        df = df.rename(columns={"T_in": "T_out", "T_out": "T_in"})
        df.to_csv(path, **csv)
    elif defect == "folder":
        path = tmp_path / "folder.csv"
        path.mkdir()
    elif defect == "no_such_file":
        path = tmp_path / "absent.csv"
    elif defect == "flaps_never_move":
        for c in ("a_c_cmd", "a_c_pos", "a_f_cmd", "a_f_pos"):
            df[c] = df[c].iloc[0]
        df.to_csv(path, **csv)
    else:
        raise AssertionError(defect)
    return path


def test_the_set_is_large_enough():
    assert len(EXPECT) >= 30


def _check(defect, path, out, returncode, stderr):
    assert returncode != 0, defect
    lines = stderr.strip().split("\n")
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    assert lines[0].startswith(("mdfpyomo: error: ", "mdfpyomo: warning: ")), lines[0]
    assert str(path) in lines[0] and EXPECT[defect] in lines[0], lines[0]
    assert not out.exists()


@pytest.mark.parametrize("defect", sorted(EXPECT))
def test_bad_log_one_line_non_zero_exit(defect, good, tmp_path, capsys):
    # the command's own entry point in this process (an exception it does
    # not turn into a message would fail the test); the subprocess test
    # below runs the installed command on a few of them, and all with -m slow
    from mdfpyomo.cli import main

    path = _make(defect, good, tmp_path)
    out = tmp_path / "fit.json"
    rc = main(["fit", str(path), "--out", str(out)])
    _check(defect, path, out, rc, capsys.readouterr().err)


#: through the installed command by default: an error and the warning (3 s of CPU each,
#: nearly all of it the command's start; the in-process test above runs every defect)
SUBPROCESS = ("binary", "flaps_never_move")


@pytest.mark.parametrize("defect", [
    d if d in SUBPROCESS else pytest.param(d, marks=pytest.mark.slow) for d in sorted(EXPECT)])
def test_bad_log_through_the_real_command(defect, good, tmp_path):
    path = _make(defect, good, tmp_path)
    out = tmp_path / "fit.json"
    r = subprocess.run(["mdfpyomo", "fit", str(path), "--out", str(out)],
                       capture_output=True, text=True, timeout=600,
                       env={**os.environ, "PATH": f"{Path(sys.executable).parent}:"
                                                  f"{os.environ.get('PATH', '')}"})
    _check(defect, path, out, r.returncode, r.stderr)


def test_no_excitation_names_the_parameters_and_columns_and_can_go_on(good, tmp_path, capsys):
    from mdfpyomo.cli import main

    path = _make("flaps_never_move", good, tmp_path)
    assert main(["fit", str(path), "--out", str(tmp_path / "fit.json")]) == 2
    line = capsys.readouterr().err.strip()
    assert line.startswith("mdfpyomo: warning: ")
    for name in ("K_f", "K_T", "gamma1", "'a_c_pos'", "'a_f_pos'"):
        assert name in line
    # what the warning offers works: X0 alone from this log, no warning
    assert main(["fit", str(path), "--params", "X0", "--out", str(tmp_path / "x0.json")]) == 0
    assert "warning" not in capsys.readouterr().err


def test_allow_range_widens_one_column(good, tmp_path):
    df = pd.read_csv(good)
    df["T_out"] += 80.0          # a hotter dryer than the ranges allow: 158..164 degC
    path = tmp_path / "hot.csv"
    df.to_csv(path, index=False)
    from mdfpyomo.logs import LogError, read_log

    with pytest.raises(LogError, match="--allow-range T_out=LO:HI"):
        read_log(path)
    out, _ = read_log(path, ranges={"T_out": (20.0, 170.0)})
    np.testing.assert_allclose(out["T_out"], df["T_out"])
    from mdfpyomo.cli import main

    assert main(["fit", str(path), "--allow-range", "T_out=20:abc",
                 "--out", str(tmp_path / "f.json")]) == 2
