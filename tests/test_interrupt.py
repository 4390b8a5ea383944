"""No half-written results: atomic files, SIGINT/SIGTERM, study reruns.

The signals go to real subprocesses: the ``mdfpyomo`` command, and a
writer that rewrites a large log in a loop until it is interrupted.
"""

from __future__ import annotations

import json
import os
import runpy
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mdfpyomo.atomic import TMP_MARK, replacing, write_text
from mdfpyomo.logs import LOG_COLUMNS

ROOT = Path(__file__).resolve().parents[1]


def _start(*args, cwd=None):
    return subprocess.Popen([sys.executable, *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _wait_for(path: Path, timeout: float) -> None:
    t0 = time.monotonic()
    while not path.exists():
        assert time.monotonic() - t0 < timeout, f"{path} did not appear"
        time.sleep(0.1)


def _temporaries(folder: Path) -> list[str]:
    return [p.name for p in folder.rglob("*") if TMP_MARK in p.name]


def test_replacing_keeps_the_old_file_when_the_writer_fails(tmp_path):
    path = tmp_path / "a.json"
    write_text(path, "old\n")
    with pytest.raises(KeyboardInterrupt):
        with replacing(path) as tmp:
            tmp.write_text("half")
            raise KeyboardInterrupt
    assert path.read_text() == "old\n"
    assert os.listdir(tmp_path) == ["a.json"]
    # a new file gets the ordinary permissions of a new file, not mkstemp's 0600
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask



def test_replacing_writes_a_device_in_place_and_follows_a_link(tmp_path):
    # renaming over a device or pipe (--out /dev/null) would replace it with a
    # regular file; a pipe stands in for the device (a regression must not
    # clobber a real /dev node)
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    with replacing(fifo) as tmp:
        assert tmp == fifo  # nothing written: a pipe blocks without a reader
    assert fifo.is_fifo()
    target = tmp_path / "target.json"
    target.write_text("old\n")
    (tmp_path / "link.json").symlink_to(target)
    write_text(tmp_path / "link.json", "new\n")
    assert (tmp_path / "link.json").is_symlink()
    assert target.read_text() == "new\n"
    assert not _temporaries(tmp_path)


#: Rows of each log the writer below writes: 50 000 rows take ~1 s of CPU to write
#: (write_log, 10 significant digits), so a signal 0.37 s after a log appeared lands
#: inside the next write (200 000 took ~4 s each, for nothing more).
N_ROWS = 50_000

WRITER = """
import sys
import numpy as np
import pandas as pd
from mdfpyomo import interrupt
from mdfpyomo.logs import LOG_COLUMNS, write_log

n = {n}
df = pd.DataFrame({c: np.arange(n, dtype=float) * 5.0 if c == "time_s" else 1.0
                   for c in LOG_COLUMNS})

def main():
    k = 0
    while True:
        write_log(df, f"{sys.argv[1]}/log{k % 3}.csv")
        k += 1

sys.exit(interrupt.run(main, prog="writer"))
"""


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_during_writes_leaves_only_complete_logs(tmp_path, sig, code):
    script = tmp_path / "writer.py"
    script.write_text(WRITER.replace("{n}", str(N_ROWS)))
    out = tmp_path / "out"
    out.mkdir()
    p = _start(str(script), str(out))
    _wait_for(out / "log1.csv", 120)
    time.sleep(0.37)  # somewhere inside a later write
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == code
    assert err.strip().count("\n") == 0 and "interrupted by" in err and "Traceback" not in err
    assert _temporaries(out) == []
    for f in out.iterdir():
        df = pd.read_csv(f)
        assert list(df.columns) == list(LOG_COLUMNS) and len(df) == N_ROWS, f.name


def _good_log(path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "mdfpyomo.cli", "simulate", "--plant", "model",
                        "--excitation", "prbs", "--duration", "1800", "--seed", "2",
                        "--noise", "--out", str(path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


# 15-25 s: kept out of the default run (10 min budget); `make test-slow` runs it
@pytest.mark.slow
def test_sigterm_during_fit_exits_143_without_a_report(tmp_path):
    log = tmp_path / "log.csv"
    _good_log(log)
    out = tmp_path / "fit"
    out.mkdir()
    p = _start("-m", "mdfpyomo.cli", "fit", str(log), "--out", str(out / "fit.json"),
               "--plot", str(out / "fit.png"))
    # inside the fit (build, simulation and Ipopt take far longer on this
    # log); on a busy machine maybe still importing, which must end the same way
    time.sleep(10.0)
    assert p.poll() is None, "the fit ended before the signal"
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 143, err
    assert err.strip().splitlines()[-1].startswith("mdfpyomo: interrupted by SIGTERM")
    assert "Traceback" not in err
    assert list(out.iterdir()) == []


# slow: 20 s of wall time at least (10 s of CPU under load); by default the signal
# path (one line, exit 130 / 143, no partial file) is the writer test's above
@pytest.mark.slow
def test_sigint_20_s_into_a_loop_leaves_no_partial_file(tmp_path):
    """A loop far longer than 20 s (3600 s simulated: on an idle machine 900 s ran in
    under 20 s), interrupted at 20 s."""
    out = tmp_path / "run"
    p = _start("-m", "mdfpyomo.cli", "loop", "--method", "perfect", "--scenario", "steps",
               "--duration", "3600", "--out", str(out))
    time.sleep(20.0)
    assert p.poll() is None, "the loop ended before the signal"
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert err.strip().splitlines()[-1].startswith("mdfpyomo: interrupted by SIGINT")
    assert "Traceback" not in err
    files = [f for f in out.rglob("*")] if out.exists() else []
    # the run writes its files only at the end: nothing, and nothing partial
    assert files == []


# 15-25 s: kept out of the default run (10 min budget); `make test-slow` runs it
@pytest.mark.slow
def test_study_rerun_skips_a_complete_run(tmp_path, capsys):
    study = runpy.run_path(str(ROOT / "studies" / "closed_loop" / "run.py"))
    out = tmp_path / "study"
    first = study["closed_loop_study"](duration=10.0, out=out, methods=("perfect",))
    stamp = (out / "perfect" / "metrics.json").stat().st_mtime_ns
    capsys.readouterr()
    again = study["closed_loop_study"](duration=10.0, out=out, methods=("perfect",))
    said = capsys.readouterr().out
    assert "skip perfect" in said and "complete" in said
    assert (out / "perfect" / "metrics.json").stat().st_mtime_ns == stamp
    assert again["perfect"].metrics["ISE"] == pytest.approx(first["perfect"].metrics["ISE"],
                                                           rel=1e-9)
    np.testing.assert_allclose(again["perfect"].timeseries["X_f_true"],
                               first["perfect"].timeseries["X_f_true"], rtol=1e-9)


@pytest.mark.slow
def test_interrupted_study_keeps_complete_runs_and_a_rerun_skips_them(tmp_path):
    study = str(ROOT / "studies" / "closed_loop" / "run.py")
    out = tmp_path / "study"
    args = (study, "--out", str(out), "--duration", "40")
    p = _start(*args)
    _wait_for(out / "perfect" / "metrics.json", 600)
    p.send_signal(signal.SIGINT)   # during the second method's run
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert err.strip().splitlines()[-1].startswith("closed_loop: interrupted by SIGINT")
    assert _temporaries(out) == []
    assert not (out / "nocomp" / "metrics.json").exists()
    assert not (out / "table.csv").exists()
    stamp = (out / "perfect" / "metrics.json").stat().st_mtime_ns
    ise = json.loads((out / "perfect" / "metrics.json").read_text())["ISE"]

    r = subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    assert "skip perfect" in r.stdout and "complete" in r.stdout
    assert "skip nocomp" not in r.stdout
    assert (out / "perfect" / "metrics.json").stat().st_mtime_ns == stamp
    table = pd.read_csv(out / "table.csv", index_col=0)
    assert table.loc["ISE", "perfect"] == pytest.approx(ise, rel=1e-9)
    assert np.isfinite(table.loc["ISE", "nocomp"])
    assert _temporaries(out) == []

    # other settings are not the same run: it runs again and says why
    r = subprocess.run([sys.executable, study, "--out", str(out), "--duration", "30"],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0 and "rerun perfect" in r.stdout, r.stderr
    assert json.loads((out / "perfect" / "metrics.json").read_text())["run"]["duration"] == 30.0
