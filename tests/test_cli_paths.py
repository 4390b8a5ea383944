"""Bad paths on the command line: one line naming the path, exit 2, before any work.

Every case runs the command's own entry point (``mdfpyomo.cli.main``) in this
process, and a few of them also run as a user runs them (a real subprocess: an
interpreter start, ~0.7 s of CPU each, for the same line). The checks are made
when the command line is read, so none of these runs solves anything.
"""

import os
import subprocess
import sys

import pytest

from mdfpyomo.cli import main
from mdfpyomo.paths import (PathError, check_distinct, check_input_file, check_output_dir,
                            check_output_file)

#: Where nothing can be created, on Linux, even by root.
NOWHERE = "/proc/mdfpyomo-nowhere"


def _run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mdfpyomo.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


@pytest.fixture
def places(tmp_path):
    """A folder, a file, a missing file and a folder whose figure.png is a folder."""
    (tmp_path / "dir").mkdir()
    (tmp_path / "file").write_text("time_s\n0\n")
    (tmp_path / "run" / "figure.png").mkdir(parents=True)
    return {"DIR": str(tmp_path / "dir"), "FILE": str(tmp_path / "file"),
            "MISSING": str(tmp_path / "missing.toml"), "RUN": str(tmp_path / "run"),
            "OK": str(tmp_path / "out" / "result"), "tmp": tmp_path}


# (arguments, the path the message must name); names in capitals are places
CASES = [
    # fit: a folder or a missing file for the log, outputs that cannot be written
    (["fit", "DIR", "--out", "OK.json"], "DIR"),
    (["fit", "MISSING", "--out", "OK.json"], "MISSING"),
    (["fit", "FILE", "--out", "DIR"], "DIR"),
    (["fit", "FILE", "--out", NOWHERE + "/x/f.json"], NOWHERE + "/x/f.json"),
    (["fit", "FILE", "--out", "FILE/f.json"], "FILE/f.json"),
    (["fit", "FILE", "--out", "OK.json", "--plot", "DIR"], "DIR"),
    (["fit", "FILE", "--out", "OK.json", "--out-params", NOWHERE + ".toml"], NOWHERE + ".toml"),
    (["fit", "FILE", "--base-params", "DIR", "--out", "OK.json"], "DIR"),
    (["fit", "FILE", "--out", "FILE"], "FILE"),
    (["fit", "FILE", "--out", "OK.json", "--plot", "OK.json"], "OK.json"),
    # loop: parameter file and run folder
    (["loop", "--params", "DIR", "--out", "OK"], "DIR"),
    (["loop", "--params", "MISSING", "--out", "OK"], "MISSING"),
    (["loop", "--out", "FILE"], "FILE"),
    (["loop", "--out", NOWHERE], NOWHERE),
    (["loop", "--out", "FILE/sub"], "FILE/sub"),
    (["loop", "--out", "RUN"], "RUN/figure.png"),
    # simulate: inputs table, parameter files, the log
    (["simulate", "--inputs", "DIR", "--out", "OK.csv"], "DIR"),
    (["simulate", "--params", "DIR", "--out", "OK.csv"], "DIR"),
    (["simulate", "--plant", "pde", "--plant-params", "DIR", "--out", "OK.csv"], "DIR"),
    (["simulate", "--plant", "pde", "--plant-params", "MISSING", "--out", "OK.csv"], "MISSING"),
    (["simulate", "--out", "DIR"], "DIR"),
    (["simulate", "--out", NOWHERE + ".csv"], NOWHERE + ".csv"),
    (["simulate", "--out", "FILE/x.csv"], "FILE/x.csv"),
    (["simulate", "--out", "OK/"], "OK/"),
    (["simulate", "--inputs", "FILE", "--out", "FILE"], "FILE"),
]


def _in_process(capsys, *args):
    """``main(args)`` in this process: (exit code, stdout, stderr)."""
    rc = main(list(args))
    out, err = capsys.readouterr()
    return rc, out, err


def _fill(text, places):
    for key in ("DIR", "FILE", "MISSING", "RUN", "OK"):
        if text == key or text.startswith(key + "/") or text.startswith(key + "."):
            return places[key] + text[len(key):]
    return text


def _check_bad_path(places, named, rc, out, err):
    assert rc == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("mdfpyomo: error: ")
    assert _fill(named, places) in lines[0]
    assert out == ""
    # checked before the work: nothing was written
    assert not (places["tmp"] / "out").exists()


@pytest.mark.parametrize("argv,named", CASES, ids=[" ".join(a) for a, _ in CASES])
def test_bad_path_is_one_line_naming_it(places, argv, named, capsys):
    _check_bad_path(places, named, *_in_process(capsys, *[_fill(a, places) for a in argv]))


#: one case of each command through the installed interpreter
SUBPROCESS = [CASES[1], CASES[13], CASES[20]]


@pytest.mark.parametrize("argv,named", SUBPROCESS, ids=[" ".join(a) for a, _ in SUBPROCESS])
def test_bad_path_through_a_real_subprocess(places, argv, named):
    r = _run(*[_fill(a, places) for a in argv])
    _check_bad_path(places, named, r.returncode, r.stdout, r.stderr)


def test_checks_create_nothing_and_leave_no_probe(tmp_path):
    assert check_output_file(tmp_path / "a" / "b" / "log.csv") == str(tmp_path / "a/b/log.csv")
    assert check_output_dir(tmp_path / "run", files=("figure.png",)) == str(tmp_path / "run")
    check_output_dir(tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_an_existing_file_may_be_replaced_but_not_read_as_a_folder(tmp_path):
    f = tmp_path / "log.csv"
    f.write_text("old")
    assert check_output_file(f) == str(f)
    assert f.read_text() == "old"
    assert check_input_file(f, "log file") == str(f)
    with pytest.raises(PathError, match="is a file; the output folder must be a folder"):
        check_output_dir(f)
    with pytest.raises(PathError, match=r"log.csv is a file, not a folder"):
        check_output_file(f / "x.json")


def test_outputs_may_not_overwrite_inputs_or_each_other(tmp_path):
    log = tmp_path / "log.csv"
    check_distinct({"--out": str(tmp_path / "fit.json"), "--plot": None}, {"LOG.csv": str(log)})
    with pytest.raises(PathError, match="given both as LOG.csv and as --out"):
        check_distinct({"--out": str(tmp_path / "." / "log.csv")}, {"LOG.csv": str(log)})
    with pytest.raises(PathError, match="given both as --out and as --plot"):
        check_distinct({"--out": "a.png", "--plot": "a.png"}, {})


@pytest.mark.parametrize("argv,needle", [
    (["simulate", "--seed", "-1"], "--seed"),
    (["simulate", "--seed", "1.5"], "--seed"),
    (["simulate", "--duration", "nan"], "--duration"),
    (["simulate", "--fine-moves", "inf", "--plant", "pde"], "--fine-moves"),
    (["loop", "--duration", "inf"], "--duration"),
    (["loop", "--seed", "x"], "--seed"),
    (["simulate", "--bogus"], "--bogus"),
    ([], "COMMAND"),
])
def test_bad_value_is_one_line(tmp_path, argv, needle, capsys):
    out = tmp_path / ("run" if argv[:1] == ["loop"] else "x.csv")
    rc, _, err = _in_process(capsys, *argv, *(["--out", str(out)] if argv else []))
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mdfpyomo: error: "), err
    assert needle in lines[0] and "Traceback" not in err
    assert not out.exists()


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs Linux's /dev/full")
def test_a_write_that_fails_during_the_run_is_one_line_exit_1():
    # /dev/full passes the checks (an existing writable file) and fails every write
    r = _run("simulate", "--duration", "20", "--out", "/dev/full")
    assert r.returncode == 1
    assert r.stderr == "mdfpyomo: error: /dev/full: cannot write (No space left on device)\n"


@pytest.mark.parametrize("argv", [
    # the model's and the plant's parameter files, and a log
    ["loop", "--params", "BIN", "--out", "OK"],
    ["simulate", "--plant", "pde", "--plant-params", "BIN", "--out", "OK.csv"],
    ["fit", "BIN", "--out", "OK.json"],
])
def test_a_binary_file_is_one_line_naming_it(places, argv, capsys):
    binary = places["tmp"] / "binary.toml"
    binary.write_bytes(b"\x00\xff\xfe\x00")
    rc, _, err = _in_process(capsys, *[str(binary) if a == "BIN" else _fill(a, places)
                                       for a in argv])
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mdfpyomo: error: "), err
    assert str(binary) in lines[0] and "Traceback" not in err
    assert not (places["tmp"] / "out").exists()
