"""The ``mdfpyomo`` command run as a user runs it (a real subprocess).

The one-line errors of bad options are checked through ``mdfpyomo.cli.main`` in
this process (an interpreter start costs ~0.7 s of CPU), one of each kind also
through a real subprocess.
"""

import subprocess
import sys

import pandas as pd
import pytest

from mdfpyomo.logs import LOG_COLUMNS
from mdfpyomo.parameters import load_parameters


def _run(*args):
    return subprocess.run([sys.executable, "-m", "mdfpyomo.cli", *args],
                          capture_output=True, text=True, timeout=300)


def test_simulate_model_writes_schema_and_set_changes_output(tmp_path):
    base, low = tmp_path / "base.csv", tmp_path / "low.csv"
    r = _run("simulate", "--plant", "model", "--duration", "300", "--out", str(base))
    assert r.returncode == 0, r.stderr
    r = _run("simulate", "--plant", "model", "--duration", "300", "--set", "K_f=44",
             "--out", str(low))
    assert r.returncode == 0, r.stderr
    a, b = pd.read_csv(base), pd.read_csv(low)
    assert list(a.columns[:len(LOG_COLUMNS)]) == list(LOG_COLUMNS)
    assert len(a) == 60
    # (13): F_in is proportional to K_f; two Ipopt solves (tol 1e-8) written
    # with 10 significant digits: the ratio holds to ~1e-8, rel=1e-6 is margin
    K_f = load_parameters().dryer.K_f
    assert (b["F_in"] / a["F_in"]).to_numpy() == pytest.approx(44 / K_f, rel=1e-6)
    # less air at the same split: less heat, wetter fibre at the end
    assert b["X_f"].iloc[-1] > a["X_f"].iloc[-1]


# 15-25 s: kept out of the default run (10 min budget); `make test-slow` runs it
@pytest.mark.slow
def test_noise_is_seeded(tmp_path):
    outs = []
    for seed in (1, 1, 2):
        p = tmp_path / f"n{len(outs)}.csv"
        r = _run("simulate", "--duration", "60", "--noise", "--seed", str(seed), "--out", str(p))
        assert r.returncode == 0, r.stderr
        outs.append(p.read_bytes())
    assert outs[0] == outs[1] and outs[0] != outs[2]


@pytest.mark.parametrize("bad,needle", [
    ("K_x=3", "'K_x'"),
    ("K_f=abc", "'K_f'"),
    ("K_f=-2", "'K_f'"),
    ("gamma1", "NAME=VALUE"),
])
def test_bad_set_is_one_line_exit_2(tmp_path, bad, needle, capsys):
    from mdfpyomo.cli import main

    argv = ["simulate", "--duration", "60", "--set", bad, "--out", str(tmp_path / "x.csv")]
    rc = main(argv)
    err = capsys.readouterr().err
    if bad == "K_x=3":   # and once as a user runs it
        r = _run(*argv)
        assert (r.returncode, r.stderr) == (rc, err)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in err


def test_bad_inputs_file_is_one_line(tmp_path):
    f = tmp_path / "in.csv"
    f.write_text("time_s,a_c_cmd,a_f_cmd\n0,50,40\n5,fifty,40\n")
    r = _run("simulate", "--inputs", str(f), "--out", str(tmp_path / "x.csv"))
    assert r.returncode == 2
    assert "row 3" in r.stderr and "a_c_cmd" in r.stderr and str(f) in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_version_is_the_package_version():
    from importlib import metadata

    r = _run("--version")
    assert r.returncode == 0
    assert r.stdout.strip() == f"mdfpyomo {metadata.version('mdfpyomo')}"


def test_top_level_help_says_what_it_does_and_lists_each_command():
    r = _run("--help")
    assert r.returncode == 0
    assert "MPC of an MDF fibre dryer" in r.stdout and "``" not in r.stdout
    listed = r.stdout.split("commands:")[1]
    for command in ("simulate", "fit", "loop", "study", "doctor"):
        assert f"\n    {command}  " in listed, command


def test_fit_help_names_the_default_and_estimable_parameters():
    from mdfpyomo.estimation.cli import PARAMS_HELP
    from mdfpyomo.estimation.fit import DEFAULT_PARAMS, ESTIMABLE

    assert f"default: {' '.join(DEFAULT_PARAMS)};" in PARAMS_HELP
    assert f"estimable: {', '.join(ESTIMABLE)})" in PARAMS_HELP


def test_quiet_prints_nothing_and_out_creates_missing_folders(tmp_path):
    out = tmp_path / "a" / "b" / "log.csv"
    r = _run("simulate", "--duration", "60", "--quiet", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and r.stderr == ""
    assert len(pd.read_csv(out)) == 12


@pytest.mark.parametrize("args,says", [
    (("--fault", "spike:X_f:700"), "--fault 'spike:X_f:700': expected KIND:SIGNAL"),
    (("--spike-size", "inf"), "argument --spike-size: 'inf' is not a finite number"),
    (("--drift-rate", "0"), "--drift-rate must be positive"),
])
def test_loop_fault_options_are_one_line_errors_before_any_work(tmp_path, args, says, capsys):
    from mdfpyomo.cli import main

    out = tmp_path / "run"
    argv = ["loop", "--duration", "20", "--quiet", *args, "--out", str(out)]
    rc = main(argv)
    err = capsys.readouterr().err
    if args[0] == "--fault":   # and once as a user runs it
        r = _run(*argv)
        assert (r.returncode, r.stderr) == (rc, err)
    assert rc == 2
    assert err.startswith("mdfpyomo: error: ") and says in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists() or not any(out.iterdir())  # nothing written
