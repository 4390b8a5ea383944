"""Validation of plant logs by ``mdfpyomo.logs.read_log`` and the one-line
errors of ``mdfpyomo fit`` (exit code 2, no traceback).

Every bad log is made from one good synthetic log (no solver needed), with
one defect, so each test shows that exactly that defect is named: the file,
the column and the first bad row.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mdfpyomo.cli import main
from mdfpyomo.logs import LOG_COLUMNS, LogError, read_log, write_log
from mdfpyomo.parameters import DATA_DIR

N = 60  # 5 min of samples


def good_log(n: int = N) -> pd.DataFrame:
    t = 5.0 * np.arange(n)
    rng = np.random.default_rng(0)
    return pd.DataFrame({
        "time_s": t, "a_c_cmd": 55.0, "a_f_cmd": 35.0, "a_c_pos": 55.0, "a_f_pos": 35.0,
        "q_f": 20.0, "T_amb": 20.0, "W_amb": 0.008, "T_hot": 330.0,
        "T_in": 186.0 + rng.normal(0, 0.5, n), "T_out": 70.0 + rng.normal(0, 0.3, n),
        "F_in": 55.0 + rng.normal(0, 0.3, n), "X_f": 11.0 + rng.normal(0, 0.05, n),
        "X0_true": 50.0,
    })


def write(tmp_path, df, name="log.csv") -> str:
    path = tmp_path / name
    df.to_csv(path, index=False)
    return str(path)


def error_of(path, **kw) -> str:
    with pytest.raises(LogError) as exc:
        read_log(path, **kw)
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith(str(path))
    return msg


def test_good_log_reads_unchanged(tmp_path):
    df = good_log()
    path = tmp_path / "good.csv"
    write_log(df, path)
    out, info = read_log(path)
    assert list(out.columns)[:len(LOG_COLUMNS)] == list(LOG_COLUMNS)
    assert "X0_true" in out.columns
    assert info.n_samples == N and info.n_filled == 0 and info.filled == {}
    # written with 10 significant digits: round trip within 5e-10 relative
    np.testing.assert_allclose(out["T_in"], df["T_in"], rtol=1e-9)


def test_columns_in_other_order_are_fine(tmp_path):
    df = good_log()
    out, _ = read_log(write(tmp_path, df[df.columns[::-1]]))
    assert out["time_s"].iloc[1] == 5.0


def test_missing_file(tmp_path):
    assert "no such log file" in error_of(tmp_path / "nope.csv")


def test_missing_column(tmp_path):
    msg = error_of(write(tmp_path, good_log().drop(columns=["T_hot"])))
    assert "missing column 'T_hot'" in msg


def test_misnamed_column_is_pointed_out(tmp_path):
    msg = error_of(write(tmp_path, good_log().rename(columns={"T_out": "Tout"})))
    assert "missing column 'T_out'" in msg and "found 'Tout'" in msg


def test_non_numeric_value(tmp_path):
    df = good_log().astype(object)
    df.loc[17, "T_in"] = "12,5"
    msg = error_of(write(tmp_path, df))
    assert "column 'T_in'" in msg and "row 18 (line 19)" in msg and "'12,5' is not a number" in msg


def test_infinite_value(tmp_path):
    df = good_log()
    df.loc[3, "F_in"] = np.inf
    assert "column 'F_in', row 4" in error_of(write(tmp_path, df))


def test_nan_run_is_an_error_without_fill_gaps(tmp_path):
    df = good_log()
    df.loc[10:13, "X_f"] = np.nan
    msg = error_of(write(tmp_path, df))
    assert "column 'X_f', row 11" in msg and "4 missing values (20 s)" in msg
    assert "--fill-gaps" in msg


def test_fill_gaps_bridges_short_runs_and_reports_them(tmp_path):
    df = good_log()
    df.loc[10:13, "X_f"] = np.nan     # 20 s
    df.loc[30, "a_c_pos"] = np.nan    # 5 s, an input
    out, info = read_log(write(tmp_path, df), fill_gaps=30)
    assert info.filled == {"a_c_pos": 1, "X_f": 4}
    assert info.n_filled == 5
    assert info.filled_outputs == {"X_f": [10, 11, 12, 13]}
    assert out["a_c_pos"].iloc[30] == 55.0          # input held
    assert np.isfinite(out["X_f"]).all()


def test_fill_gaps_refuses_long_runs(tmp_path):
    df = good_log()
    df.loc[10:19, "T_out"] = np.nan   # 50 s
    msg = error_of(write(tmp_path, df), fill_gaps=30)
    assert "column 'T_out', row 11" in msg and "longer than --fill-gaps 30" in msg


def test_missing_rows_are_uneven_sampling_unless_filled(tmp_path):
    df = good_log().drop(index=[20, 21])
    path = write(tmp_path, df)
    msg = error_of(path)
    assert "column 'time_s', row 21" in msg and "10 s of samples missing" in msg
    out, info = read_log(path, fill_gaps=10)
    assert len(out) == N and info.n_filled == 2
    np.testing.assert_allclose(np.diff(out["time_s"]), 5.0)


def test_duplicated_time(tmp_path):
    df = good_log()
    df.loc[7, "time_s"] = df.loc[6, "time_s"]
    msg = error_of(write(tmp_path, df))
    assert "column 'time_s', row 8" in msg and "duplicated time 30 s" in msg


def test_decreasing_time(tmp_path):
    df = good_log()
    df.loc[7, "time_s"] = 20.0
    msg = error_of(write(tmp_path, df))
    assert "column 'time_s', row 8" in msg and "time decreases" in msg


def test_uneven_sampling(tmp_path):
    df = good_log()
    df.loc[9:, "time_s"] += 2.0
    msg = error_of(write(tmp_path, df))
    assert "column 'time_s', row 10" in msg and "uneven sampling, step 7 s" in msg


def test_flap_outside_0_100(tmp_path):
    df = good_log()
    df.loc[5, "a_f_pos"] = 104.0
    msg = error_of(write(tmp_path, df))
    assert "column 'a_f_pos', row 6" in msg and "0..100" in msg


def test_flaps_as_fractions(tmp_path):
    df = good_log()
    for c in ("a_c_cmd", "a_c_pos"):
        df[c] = df[c] / 100
    msg = error_of(write(tmp_path, df))
    assert "column 'a_c_cmd'" in msg and "look like fractions" in msg


def test_moisture_as_fraction_instead_of_percent(tmp_path):
    df = good_log()
    df["X_f"] = df["X_f"] / 100
    msg = error_of(write(tmp_path, df))
    assert "column 'X_f', row 1" in msg and "look like fractions" in msg and "%" in msg


def test_temperature_in_fahrenheit(tmp_path):
    df = good_log()
    for c in ("T_amb", "T_hot", "T_in", "T_out"):
        df[c] = df[c] * 1.8 + 32
    msg = error_of(write(tmp_path, df))
    assert "column 'T_amb', row 1" in msg and "degF" in msg


def test_outlet_temperature_in_fahrenheit_alone(tmp_path):
    df = good_log()
    df["T_out"] = df["T_out"] * 1.8 + 32      # ~158 degF: above the 150 degC limit
    msg = error_of(write(tmp_path, df))
    assert "column 'T_out', row 1" in msg and "degF" in msg


def test_inlet_in_fahrenheit_inside_its_range_breaks_the_temperature_order(tmp_path):
    df = good_log()
    df["T_hot"] = 200.0
    df["T_in"] = 130.0 * 1.8 + 32              # 266 "degC": inside 50..300, above T_hot
    msg = error_of(write(tmp_path, df))
    assert "column 'T_in', row 1" in msg and "T_hot" in msg and "degF" in msg


def test_allow_range_replaces_one_range(tmp_path):
    df = good_log()
    df["T_out"] = 160.0
    path = write(tmp_path, df)
    assert "--allow-range T_out=LO:HI" in error_of(path)
    out, _ = read_log(path, ranges={"T_out": (20.0, 170.0)})
    assert (out["T_out"] == 160.0).all()


def test_temperature_in_kelvin(tmp_path):
    df = good_log()
    df["T_amb"] = df["T_amb"] + 273.15
    msg = error_of(write(tmp_path, df))
    assert "column 'T_amb'" in msg and "kelvin" in msg


def test_ambient_humidity_in_g_per_kg(tmp_path):
    df = good_log()
    df["W_amb"] = df["W_amb"] * 1000
    msg = error_of(write(tmp_path, df))
    assert "column 'W_amb', row 1" in msg and "kg/kg" in msg


def test_negative_flow(tmp_path):
    df = good_log()
    df.loc[12, "q_f"] = -1.0
    assert "column 'q_f', row 13" in error_of(write(tmp_path, df))


def test_too_short(tmp_path):
    msg = error_of(write(tmp_path, good_log(5)))
    assert "only 5 samples" in msg


def test_not_a_csv(tmp_path):
    path = tmp_path / "empty.csv"
    path.write_text("")
    assert "not a readable CSV" in error_of(path)


@pytest.mark.parametrize("defect", ["missing_column", "non_numeric", "nan", "decreasing",
                                    "fahrenheit", "fraction"])
def test_fit_cli_one_line_error_exit_2(tmp_path, capsys, defect):
    df = good_log().astype(object)
    if defect == "missing_column":
        df = df.drop(columns=["F_in"])
    elif defect == "non_numeric":
        df.loc[4, "T_out"] = "n/a?"
    elif defect == "nan":
        df.loc[4, "T_out"] = np.nan
    elif defect == "decreasing":
        df.loc[4, "time_s"] = 0.0
    elif defect == "fahrenheit":
        df["T_amb"] = 68.0
    elif defect == "fraction":
        df["X_f"] = 0.11
    path = write(tmp_path, df)
    rc = main(["fit", path, "--out", str(tmp_path / "fit.json")])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("mdfpyomo: error: ") and err.count("\n") == 1
    assert "Traceback" not in err and path in err
    assert not (tmp_path / "fit.json").exists()


def test_fit_cli_bad_options_exit_2(tmp_path, capsys):
    path = tmp_path / "good.csv"
    write_log(good_log(), path)
    for argv in (["--params", "K_f", "nonsense"], ["--holdout", "1.5"],
                 ["--fix", "K_f=abc"], ["--params", "K_f", "--fix", "K_f=50"],
                 ["--sigma", "T_in=-1"], ["--fill-gaps", "-5"]):
        rc = main(["fit", str(path), "--out", str(tmp_path / "f.json"), *argv])
        err = capsys.readouterr().err
        assert rc == 2, argv
        assert err.startswith("mdfpyomo: error: ") and err.count("\n") == 1, (argv, err)


def test_fit_refuses_T_fin_with_X0_estimated(tmp_path, capsys):
    # T_fin and X0 move T_out through (8) alike: estimated together the fit
    # would trade one for the other along a ridge the log cannot resolve
    log = DATA_DIR / "logs" / "pde_steps_seed3.csv"
    rc = main(["fit", str(log), "--params", "K_f", "T_fin", "--out", str(tmp_path / "f.json")])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("mdfpyomo: error: T_fin cannot be estimated with X0")
    assert err.count("\n") == 1 and not (tmp_path / "f.json").exists()
