"""The controller on a live plant: OPC UA server and client on 127.0.0.1, accelerated time.

Default run: the write guard, the tag map, the value screen, the refused
anonymous write (a real server in this process) and NaN / frozen tags
caught through a real server and client in this process.  Marked slow:
the step test through OPC UA against ``mdfpyomo loop`` in process, a
server stopped (SIGSTOP) for 20 s of plant time then killed and restarted,
with ``mdfpyomo serve`` and ``mdfpyomo run`` as subprocesses, and MAN /
AUTO with an operator and the watchdog (in this process).  Every
server listens on a free port the test picks and is stopped by the test.
"""

from __future__ import annotations

import asyncio
import math
import os
import random
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

asyncua = pytest.importorskip("asyncua")
from asyncua import Client, ua  # noqa: E402

from mdfpyomo.live.certs import PASSWORD_ENV, Pki, add_user, make_pki, read_credentials  # noqa: E402
from mdfpyomo.live.guard import GuardLimits, WriteGuard  # noqa: E402
from mdfpyomo.live.quality import screen_values, tag_quality  # noqa: E402
from mdfpyomo.live.tags import TagError, load_tags  # noqa: E402
from mdfpyomo.logs import read_log  # noqa: E402

MDFPYOMO = Path(sys.executable).with_name("mdfpyomo")
LIMITS = GuardLimits()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    root = tmp_path_factory.mktemp("live") / "pki"
    pki = make_pki(root)
    add_user(pki, "hmi", "viewer")
    return pki


def check_commands(cmd: pd.DataFrame, column_c="a_c_cmd", column_f="a_f_cmd") -> None:
    """Every command within 5..100 % and within 5 % of the one before."""
    for col in (column_c, column_f):
        v = cmd[col].to_numpy(dtype=float)
        assert np.isfinite(v).all(), col
        assert (v >= LIMITS.u_min - 1e-9).all() and (v <= LIMITS.u_max + 1e-9).all(), col
        assert (np.abs(np.diff(v)) <= LIMITS.du_max + 1e-9).all(), col


# ---------------------------------------------------------------- no network
def test_the_guard_never_sends_a_command_outside_the_limits_or_the_rate():
    rng = random.Random(3)
    guard = WriteGuard(LIMITS, {"a_c": 13.0, "a_f": 12.0})
    sent = [dict(guard.u_last)]
    for _ in range(2000):
        proposal = {i: rng.choice([math.nan, -50.0, 250.0, rng.uniform(-20, 120)])
                    for i in ("a_c", "a_f")}
        read_back = None if rng.random() < 0.2 else dict(sent[-1])
        cmd, why = guard(proposal, read_back)
        assert cmd is not None
        assert guard.check(cmd, sent[-1]), (proposal, cmd, why)
        if any(math.isnan(v) for v in proposal.values()):
            assert "nan" in why
        sent.append(cmd)
    # a reference so far outside the limits that no command can satisfy both: nothing is sent
    assert WriteGuard(LIMITS, {"a_c": -20.0, "a_f": 12.0})({"a_c": 10.0, "a_f": 12.0}) == (
        None, "unreachable")


def test_a_bad_tag_map_is_one_line_naming_the_file_and_key(tmp_path):
    assert load_tags().read["X_f"] == "ns=2;s=Dryer.X_f"
    bad = tmp_path / "tags.toml"
    text = Path(load_tags().path).read_text().replace('X_f = "ns=2;s=Dryer.X_f"\n', "")
    bad.write_text(text)
    with pytest.raises(TagError, match=r"tags.toml: \[read\] X_f: missing"):
        load_tags(bad)
    good = Path(load_tags().path).read_text()
    bad.write_text(good.replace("[read]\n", '[read]\nT_inn = "ns=2;s=x"\n'))
    with pytest.raises(TagError, match=r"\[read\] T_inn: unknown name"):
        load_tags(bad)


def test_status_timestamp_and_nan_are_judged_as_documented():
    import datetime

    now = datetime.datetime.now(datetime.timezone.utc)
    old = now - datetime.timedelta(seconds=3)

    def dv(v, status=ua.StatusCodes.Good, stamp=now):
        return ua.DataValue(ua.Variant(v, ua.VariantType.Double),
                            StatusCode=ua.StatusCode(status), SourceTimestamp=stamp)

    assert tag_quality(dv(1.0), now, 1.0) == ""
    assert tag_quality(dv(1.0, ua.StatusCodes.BadSensorFailure), now, 1.0) == "bad"
    assert tag_quality(dv(1.0, stamp=old), now, 1.0) == "stale"
    assert tag_quality(dv(1.0, stamp=old), None, 1.0) == ""  # a command keeps its stamp
    assert tag_quality(dv(math.nan), now, 1.0) == "nan"
    last = {"q_f": 23.0}
    out, held = screen_values({"X_f": math.nan, "T_in": 180.0, "F_in": 50.0, "T_out": 1.0,
                               "q_f": 99.0},
                              {"X_f": "nan", "F_in": "stale", "T_out": "bad", "q_f": "bad"},
                              last)
    assert math.isnan(out["X_f"]) and out["T_in"] == 180.0
    assert out["F_in"] is None and out["T_out"] is None  # missing samples for the MHE
    assert held["q_f"] == 23.0  # an input holds its last good value


# ---------------------------------------------------------------- one process
def _serve_cfg(tmp_path, pki, **kw):
    from mdfpyomo.live.server import ServeConfig

    return ServeConfig(port=free_port(), pki=pki.root, out=tmp_path / "serve", **kw)


async def _start_server(cfg, pki, start_flaps=(13.2, 12.0)):
    from mdfpyomo.live.plant import ServedPlant
    from mdfpyomo.live.server import PlantServer

    plant = ServedPlant(cfg.plant, cfg.scenario, cfg.seed, cfg.actuator, None, start_flaps)
    server = PlantServer(cfg, plant, pki)
    task = asyncio.ensure_future(server.run())
    # a generous wait, not a measurement: the server first finds the plant's resting
    # point, which takes long on a loaded machine
    for _ in range(1200):
        if (cfg.out / "endpoint.txt").exists():
            return server, task
        if task.done():
            task.result()  # the server's own error, not a timeout
        await asyncio.sleep(0.05)
    raise AssertionError("the server did not start within 60 s")


def test_an_anonymous_or_unauthorised_write_is_refused(tmp_path, pki):
    cfg = _serve_cfg(tmp_path, pki, speed=5.0)
    user, password = read_credentials(pki, "controller")

    async def main():
        from mdfpyomo.live.certs import CLIENT_URI
        from asyncua.crypto.security_policies import SecurityPolicyBasic256Sha256

        server, task = await _start_server(cfg, pki)
        try:
            anon = Client(cfg.url)
            await anon.connect()
            node = anon.get_node("ns=2;s=Dryer.a_c_cmd")
            before = await node.read_value()  # reading is allowed
            with pytest.raises(ua.uaerrors.BadUserAccessDenied):
                await node.write_value(ua.DataValue(ua.Variant(60.0, ua.VariantType.Double)))
            await anon.disconnect()

            async def secure(name, pw):
                c = Client(cfg.url)
                c.application_uri = CLIENT_URI
                c.set_user(name)
                c.set_password(pw)
                await c.set_security(SecurityPolicyBasic256Sha256, str(pki.client_cert),
                                     str(pki.client_key), server_certificate=str(pki.server_cert))
                await c.connect()
                return c

            with pytest.raises(Exception):  # a wrong password: no session at all
                await secure("controller", "not-the-password")
            viewer = await secure("hmi", read_credentials(pki, "hmi")[1])
            with pytest.raises(ua.uaerrors.BadUserAccessDenied):
                await viewer.get_node("ns=2;s=Dryer.a_c_cmd").write_value(
                    ua.DataValue(ua.Variant(60.0, ua.VariantType.Double)))
            await viewer.disconnect()
            ctl = await secure(user, password)
            await ctl.get_node("ns=2;s=Dryer.a_c_cmd").write_value(
                ua.DataValue(ua.Variant(before + 1.0, ua.VariantType.Double)))
            await ctl.disconnect()
            await asyncio.sleep(2 * cfg.period)
        finally:
            server.stop()
            await task
        return before

    before = asyncio.run(main())
    writes = pd.read_csv(cfg.out / "writes.csv")
    refused = writes[writes["result"] == "refused"]
    assert set(refused["user"]) == {"anonymous", "hmi"}
    assert (refused["tag"] == "a_c_cmd").all() and (refused["value"] == 60.0).all()
    ok = writes[(writes["result"] == "accepted") & (writes["tag"] == "a_c_cmd")]
    assert list(ok["user"]) == ["controller"]
    cmd = pd.read_csv(cfg.out / "commands.csv")
    assert 60.0 not in set(cmd["a_c_cmd"]) and (cmd["a_c_cmd"] == before + 1.0).any()
    for f in (cfg.out / "writes.csv", cfg.out / "commands.csv"):
        assert password not in f.read_text()


def test_nan_and_frozen_tags_are_detected_and_the_log_reads_as_a_plant_log(tmp_path, pki):
    from mdfpyomo.live.client import LiveRun, RunConfig
    from mdfpyomo.live.tag_faults import parse_tag_fault
    from mdfpyomo.loop.runner import LoopConfig
    from mdfpyomo.parameters import DEFAULT_CONTROLLER_PARAMS, load_parameters

    faults = (parse_tag_fault("nan:X_f:10:10"), parse_tag_fault("frozen:T_in:25:25"),
              parse_tag_fault("nan:a_c_pos:15:10"))
    # perfect flaps: the controller's small moves move them, and the frozen test flags a
    # repeated value only while the inputs move
    cfg = _serve_cfg(tmp_path, pki, speed=5.0, faults=faults, scenario_start="now",
                     actuator="perfect")
    user, password = read_credentials(pki, "controller")
    params = load_parameters(DEFAULT_CONTROLLER_PARAMS)
    run_cfg = RunConfig(url=cfg.url, out=tmp_path / "run", speed=cfg.speed, duration=60.0,
                        progress=False)
    live = LiveRun(run_cfg, LoopConfig(method="perfect", progress=False), params, load_tags(),
                   pki, password)

    async def main():
        server, task = await _start_server(cfg, pki)
        try:
            await live.run()
        finally:
            server.stop()
            await task

    asyncio.run(main())
    log = pd.read_csv(run_cfg.out / "log.csv", keep_default_na=False)
    assert len(log) >= 12
    assert (log["quality_X_f"] == "nan").sum() >= 2
    assert (log["flag_X_f"] == "nan").sum() >= 2      # the MHE's screen, as in simulation
    assert (log["flag_T_in"] == "frozen").sum() >= 1
    assert (log["quality_a_c_pos"] == "nan").sum() >= 1  # an input: held, not used
    df, info = read_log(run_cfg.out / "log.csv")       # readable as a plant log as it is
    assert info.n_filled == 0 and np.isfinite(df["a_c_pos"]).all()
    check_commands(pd.read_csv(cfg.out / "commands.csv"))
    check_commands(pd.read_csv(cfg.out / "commands.csv"), "a_c_written", "a_f_written")
    assert (log["source"] == "nmpc").sum() >= len(log) // 2


# ---------------------------------------------------------------- subprocesses
class Proc:
    """A subprocess of the command, stopped and waited for at the end of a test."""

    def __init__(self, args, log: Path, env):
        self.log = log
        self.f = open(log, "w")
        self.p = subprocess.Popen([str(MDFPYOMO), *args], stdout=self.f,
                                  stderr=subprocess.STDOUT, env=env)

    def stop(self, sig=signal.SIGTERM, timeout=60.0) -> int:
        if self.p.poll() is None:
            self.p.send_signal(sig)
            try:
                self.p.wait(timeout)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()
        self.f.close()
        return self.p.returncode


def _env(pki):
    env = dict(os.environ, MDFPYOMO_PKI=str(pki.root))
    env.pop(PASSWORD_ENV, None)
    return env


def _wait(path: Path, timeout: float, what=None) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if path.exists() and (what is None or what(path)):
            return
        time.sleep(0.2)
    raise AssertionError(f"{path}: not there after {timeout:g} s")


def _rows(path: Path) -> int:
    return max(0, len(path.read_text().splitlines()) - 1) if path.exists() else 0


@pytest.fixture(scope="module")
def rest_flaps():
    """The loop's starting flaps (computed once; the server skips their search)."""
    from mdfpyomo.control.nmpc_config import NMPCConfig
    from mdfpyomo.loop.runner import rest_start
    from mdfpyomo.parameters import load_parameters
    from mdfpyomo.plant.disturbances import scenario_table
    from mdfpyomo.plant.parameters import load_plant_parameters
    from mdfpyomo.plant.simulator import Plant

    pp, op = load_plant_parameters(), load_parameters().operating
    a_c0, a_f0, _ = rest_start(Plant(pp, op=op), scenario_table("steps", op, pp), NMPCConfig())
    return f"{a_c0!r},{a_f0!r}"


# a sample every 2.5 s: the NMPC's solve at the set-point step (18 Ipopt iterations) took
# 1.5-3.2 s on the 2-core machine loaded by other jobs; at speed 2.5 (1.6 s for both solves)
# it ran late once under load 10-13 and the shifted plan cost 12 % of ISE
SPEED = 2.0


@pytest.mark.slow
def test_the_step_test_through_opc_ua_matches_the_loop_in_process(tmp_path, pki, rest_flaps):
    from mdfpyomo.loop.runner import LoopConfig, run_loop
    from mdfpyomo.parameters import DEFAULT_CONTROLLER_PARAMS, load_parameters

    # first in process, then through OPC UA: two busy processes at a time, not three
    res = run_loop(LoopConfig(method="mpc-windup", scenario="steps", duration=600.0,
                              progress=False), load_parameters(DEFAULT_CONTROLLER_PARAMS))
    port, env = free_port(), _env(pki)
    server = Proc(["serve", "--speed", str(SPEED), "--port", str(port), "--start-flaps",
                   rest_flaps, "--out", str(tmp_path / "serve")], tmp_path / "serve.txt", env)
    client = Proc(["run", "--connect", f"opc.tcp://127.0.0.1:{port}/", "--speed", str(SPEED),
                   "--method", "mpc-windup", "--duration", "600", "--out", str(tmp_path / "run")],
                  tmp_path / "run.txt", env)
    try:
        assert client.p.wait(900) == 0, (tmp_path / "run.txt").read_text()[-2000:]
    finally:
        client.stop()
        assert server.stop() == 143
    log = pd.read_csv(tmp_path / "run" / "log.csv", keep_default_na=False)
    assert len(log) == 120 and (log["link"] == "fresh").all()
    e = log["X_f_true"].to_numpy(float) - log["X_fR"].to_numpy(float)
    ise_live, ise_loop = float(np.sum(e ** 2) * 5.0), res.metrics["ISE"]
    print(f"ISE through OPC UA {ise_live:.1f}, in process {ise_loop:.1f}, "
          f"late samples {(log['late'].astype(str) == '1').sum()}")
    assert abs(ise_live - ise_loop) <= 0.10 * ise_loop
    check_commands(pd.read_csv(tmp_path / "serve" / "commands.csv"))
    read_log(tmp_path / "run" / "log.csv")


@pytest.mark.slow
def test_a_server_stopped_then_restarted_the_client_holds_reconnects_and_resumes(
        tmp_path, pki, rest_flaps):
    port, env = free_port(), _env(pki)
    args = ["serve", "--speed", str(SPEED), "--port", str(port), "--start-flaps", rest_flaps]
    server = Proc(args + ["--out", str(tmp_path / "serve1")], tmp_path / "serve1.txt", env)
    run = tmp_path / "run"
    # no --speed: the client takes the sample period from the server's period_s tag
    client = Proc(["run", "--connect", f"opc.tcp://127.0.0.1:{port}/", "--out", str(run)],
                  tmp_path / "run.txt", env)
    server2 = None
    try:
        _wait(run / "log.csv", 300, lambda p: _rows(p) >= 10)
        server.p.send_signal(signal.SIGSTOP)           # frozen for 20 s of plant time
        time.sleep(20.0 / SPEED)
        server.p.send_signal(signal.SIGCONT)
        n = _rows(run / "log.csv")
        _wait(run / "log.csv", 120, lambda p: _rows(p) >= n + 15)
        assert server.stop(signal.SIGKILL) == -signal.SIGKILL
        n = _rows(run / "log.csv")
        _wait(run / "log.csv", 60, lambda p: _rows(p) >= n + 3)
        n = _rows(tmp_path / "serve1" / "commands.csv")
        # restarted on its folder: it carries on its record (flaps, clocks)
        server2 = Proc(args + ["--out", str(tmp_path / "serve1")], tmp_path / "serve2.txt", env)
        _wait(tmp_path / "serve1" / "commands.csv", 300, lambda p: _rows(p) >= n + 25)
    finally:
        assert client.stop() == 143
        server.stop()
        if server2 is not None:
            server2.stop()
    log = pd.read_csv(run / "log.csv", keep_default_na=False)
    print(log["link"].value_counts().to_dict())
    assert {"lost", "fresh", "restart"} <= set(log["link"]) or {"stale", "fresh", "restart"} <= set(
        log["link"])
    held = log[log["link"].isin(["lost", "stale"])]
    assert (held["source"] == "hold").all()
    after = log.iloc[-10:]
    assert (after["link"] == "fresh").all() and (after["source"] == "nmpc").any()
    df, _ = read_log(run / "log.csv")
    assert len(df) == len(log)
    record = pd.read_csv(tmp_path / "serve1" / "commands.csv")
    assert (np.diff(record["sample"]) == 1).all()      # one record across the restart
    check_commands(record)                              # applied
    check_commands(record, "a_c_written", "a_f_written")  # as the client wrote them
    print(f"{len(record)} samples in the server's record, {len(log)} in the client's log")


@pytest.mark.slow
def test_man_auto_is_bumpless_and_the_watchdog_holds_the_flaps(tmp_path, pki):
    from mdfpyomo.live.certs import CLIENT_URI
    from mdfpyomo.live.client import LiveRun, RunConfig
    from mdfpyomo.loop.runner import LoopConfig
    from mdfpyomo.parameters import DEFAULT_CONTROLLER_PARAMS, load_parameters
    from asyncua.crypto.security_policies import SecurityPolicyBasic256Sha256

    add_user(pki, "op", "operator")
    cfg = _serve_cfg(tmp_path, pki, speed=5.0, watchdog=2, actuator="perfect")
    run_cfg = RunConfig(url=cfg.url, out=tmp_path / "run", speed=cfg.speed, progress=False)
    live = LiveRun(run_cfg, LoopConfig(method="perfect", progress=False),
                   load_parameters(DEFAULT_CONTROLLER_PARAMS), load_tags(), pki,
                   read_credentials(pki, "controller")[1])
    log_csv = run_cfg.out / "log.csv"

    async def operator():
        while _rows(log_csv) < 5:
            await asyncio.sleep(0.1)
        c = Client(cfg.url)
        c.application_uri = CLIENT_URI
        c.set_user("op")
        c.set_password(read_credentials(pki, "op")[1])
        await c.set_security(SecurityPolicyBasic256Sha256, str(pki.client_cert),
                             str(pki.client_key), server_certificate=str(pki.server_cert))
        await c.connect()
        mode, cmd = c.get_node("ns=2;s=Dryer.mode"), c.get_node("ns=2;s=Dryer.a_c_cmd")
        await mode.write_value(ua.DataValue(ua.Variant("MAN", ua.VariantType.String)))
        n = _rows(log_csv)
        while _rows(log_csv) < n + 2:  # the controller has seen MAN and stopped writing
            await asyncio.sleep(0.1)
        manual = await c.get_node("ns=2;s=Dryer.a_c_out").read_value() - 3.0
        await cmd.write_value(ua.DataValue(ua.Variant(manual, ua.VariantType.Double)))
        n = _rows(log_csv)
        while _rows(log_csv) < n + 6:
            await asyncio.sleep(0.1)
        await mode.write_value(ua.DataValue(ua.Variant("AUTO", ua.VariantType.String)))
        n = _rows(log_csv)
        while _rows(log_csv) < n + 6:
            await asyncio.sleep(0.1)
        await c.disconnect()
        live.stop()
        return manual

    async def main():
        server, task = await _start_server(cfg, pki, start_flaps=(12.0, 11.0))
        try:
            run = asyncio.ensure_future(live.run())
            manual = await operator()
            await run
            await asyncio.sleep(6 * cfg.period)  # the heartbeat is silent: the watchdog trips
        finally:
            server.stop()
            await task
        return manual

    manual = asyncio.run(main())
    log = pd.read_csv(log_csv, keep_default_na=False)
    man = log[log["mode"] == "MAN"]
    assert len(man) >= 4 and (man["source"] == "track").all()
    rec = pd.read_csv(cfg.out / "commands.csv", keep_default_na=False)
    assert (np.abs(rec["a_c_cmd"] - manual) < 1e-6).sum() >= 3  # the operator's command applied
    back = log.index[(log["mode"] == "AUTO") & (log.index > man.index[-1])][0]
    # bumpless: the first AUTO command moves at most the rate limit from the operator's
    assert abs(log["a_c_cmd"][back] - manual) <= LIMITS.du_max + 1e-9
    check_commands(rec)
    trip = rec[rec["action"] == "watchdog-hold"]
    assert len(trip) == 1 and (rec["mode"].iloc[-1] == "MAN")
    after = rec.loc[trip.index[0]:]
    assert (after["a_c_cmd"] == after["a_c_cmd"].iloc[0]).all()  # held where they were
