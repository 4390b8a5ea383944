"""The plant as an OPC UA server on wall-clock time (``mdfpyomo serve``).

Every P = 5 s / speed of wall time (tick k, plant time t_k = 5 k s) the server

1. takes the flap commands in effect: the command tags as written, checked
   as a DCS would (a NaN or a value outside 5..100 % is not applied and the
   flap holds; a move beyond 5 % per sample is clamped; in MAN a write of
   the controller is not applied);
2. runs the watchdog: a heartbeat that has not changed for more than N
   ticks (after its first change) holds the flaps where they are and sets
   the mode to MAN; a tick the server itself was late for (frozen, stopped)
   does not count against the heartbeat;
3. steps the plant over [t_{k-1}, t_k) with those commands
   (:class:`mdfpyomo.live.plant.ServedPlant`), then publishes the reading at
   t_k: every value with the tick's source timestamp and status Good (or
   the fault of ``--fault``, :mod:`mdfpyomo.live.tag_faults`), the sample
   counter last, so that a client that sees a new counter reads a whole sample;
   ``a_c_out``, ``a_f_out`` hold the commands applied (the DCS's outputs:
   what a client's rate limit counts from);
4. appends one row to ``commands.csv``: the commands written and the
   commands applied over [t_{k-1}, t_k), the mode, the watchdog, the
   positions.  Every write request from a client (accepted or refused, with
   its user name, never a password) goes to ``writes.csv``.

A late tick (the process was stopped) is not caught up: the plant resumes
where it stopped, as a frozen simulation would.  A server started on the
folder of an earlier one carries on its record: the plant at rest at the
last applied commands, the sample counter and the scenario going on (a
new ``run_id`` tells the client).  SIGTERM or SIGINT stops
the server at the end of a tick.
"""

from __future__ import annotations

import asyncio
import datetime
import logging
import math
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from asyncua import Server, ua
from asyncua.common.callback import CallbackType

from mdfpyomo import interrupt
from mdfpyomo.live.access import PasswordUsers, Refusals, user_label
from mdfpyomo.live.certs import CLIENT_URI, SERVER_URI, Pki, load_users
from mdfpyomo.live.csvlog import AppendCsv
from mdfpyomo.live.guard import GuardLimits
from mdfpyomo.live.tag_faults import TagFaults
from mdfpyomo.logs import SAMPLE_TIME

log = logging.getLogger("mdfpyomo.live")

NAMESPACE = "urn:mdfpyomo:dryer"
#: Served values (Double), in the plant's reading.
VALUE_TAGS = ("X_f", "T_in", "T_out", "F_in", "a_c_pos", "a_f_pos", "q_f", "T_amb", "W_amb",
              "T_hot", "X_fR", "X_f_true")
#: Tags a client may write.
WRITABLE = ("a_c_cmd", "a_f_cmd", "heartbeat", "mode")
MODES = ("MAN", "AUTO")
SECURITY = ("both", "encrypt", "sign")

COMMAND_COLUMNS = ["time_s", "scenario_s", "sample", "wall_time", "mode", "a_c_written", "a_f_written",
                   "writer", "a_c_cmd", "a_f_cmd", "action", "heartbeat", "heartbeat_age",
                   "watchdog", "late_tick", "a_c_pos", "a_f_pos", "X_f", "X_f_true", "X_fR"]
WRITE_COLUMNS = ["wall_time", "time_s", "user", "tag", "value", "result"]


@dataclass(frozen=True)
class ServeConfig:
    """A served plant.

    Attributes
    ----------
    plant : ``pde`` or ``model``.
    scenario, seed : the disturbance scenario and its seed (as ``mdfpyomo loop``).
    actuator : ``sticky`` or ``perfect`` flaps.
    speed : wall-clock speed-up F: one sample every 5 / F s.
    host, port : where to listen.
    watchdog : heartbeat silence, in samples, after which the flaps hold and the mode is MAN.
    start_mode : the mode at start.
    security : secured endpoints: ``both`` (Basic256Sha256 Sign and SignAndEncrypt),
        ``encrypt`` or ``sign``.
    anonymous_read : also an endpoint without security for anonymous read-only clients.
    pki : the PKI folder (:mod:`mdfpyomo.live.certs`).
    out : folder of commands.csv, writes.csv and endpoint.txt.
    duration : stop after this plant time, s (None: run until stopped).
    faults : tag faults (:mod:`mdfpyomo.live.tag_faults`).
    params : model parameter file of the ``model`` plant.
    limits : the DCS's command limits.
    scenario_start : ``heartbeat`` (the scenario starts at the controller's
        first heartbeat) or ``now`` (at the server's start).
    start_flaps : (a_c, a_f) the plant starts at rest at, % (None: the
        resting point of the first set point, as ``mdfpyomo loop``).
    """

    plant: str = "pde"
    scenario: str = "steps"
    seed: int = 0
    actuator: str = "sticky"
    speed: float = 1.0
    host: str = "127.0.0.1"
    port: int = 4840
    watchdog: int = 4
    start_mode: str = "AUTO"
    security: str = "both"
    anonymous_read: bool = True
    pki: Path | None = None
    out: Path = Path("serve")
    duration: float | None = None
    faults: tuple = ()
    params: Path | None = None
    limits: GuardLimits = field(default_factory=GuardLimits)
    scenario_start: str = "heartbeat"
    start_flaps: tuple | None = None

    @property
    def period(self) -> float:
        """Wall time of one sample, s."""
        return SAMPLE_TIME / self.speed

    @property
    def url(self) -> str:
        return f"opc.tcp://{self.host}:{self.port}/"


def _now() -> datetime.datetime:
    return datetime.datetime.now(datetime.timezone.utc)


class PlantServer:
    """The OPC UA server of one plant (module docstring)."""

    def __init__(self, cfg: ServeConfig, plant, pki: Pki):
        self.cfg = cfg
        self.plant = plant
        self.pki = pki
        self.faults = TagFaults(cfg.faults)
        self.stop_signal = None
        self.stopping = False
        self.applied = dict(plant.u0)
        self.writer = {"a_c_cmd": "", "a_f_cmd": ""}
        self.writer_role = {"a_c_cmd": "", "a_f_cmd": ""}
        self.heartbeat = 0            # the tag's value at start: its first change arms the watchdog
        self.silent = 0
        self.armed = False
        self.tripped = False
        self.k = plant.k

    # ---------------------------------------------------------------- set-up
    async def _build(self) -> None:
        cfg = self.cfg
        self.users = PasswordUsers(load_users(self.pki.users))
        server = Server(user_manager=self.users)
        await server.init()
        server.set_endpoint(cfg.url)
        server.set_server_name("mdfpyomo dryer plant")
        await server.set_application_uri(SERVER_URI)
        await server.load_certificate(str(self.pki.server_cert))
        await server.load_private_key(str(self.pki.server_key))
        policies = {"both": [ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt,
                             ua.SecurityPolicyType.Basic256Sha256_Sign],
                    "encrypt": [ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt],
                    "sign": [ua.SecurityPolicyType.Basic256Sha256_Sign]}[cfg.security]
        if cfg.anonymous_read:
            policies = [ua.SecurityPolicyType.NoSecurity] + policies
        server.set_security_policy(policies, permission_ruleset=Refusals(self.users,
                                                                         self._refused))
        tokens = [ua.UserNameIdentityToken] + ([ua.AnonymousIdentityToken]
                                               if cfg.anonymous_read else [])
        server.set_identity_tokens(tokens)
        await self._trust(server)
        idx = await server.register_namespace(NAMESPACE)
        dryer = await server.nodes.objects.add_object(ua.NodeId("Dryer", idx), "Dryer")
        self.nodes = {}
        r = self.plant.reading
        specs = [(n, float(r[n]), ua.VariantType.Double) for n in VALUE_TAGS]
        specs += [(f"{i}_out", self.applied[i], ua.VariantType.Double) for i in ("a_c", "a_f")]
        specs += [("period_s", cfg.period, ua.VariantType.Double),
                  ("time_s", 0.0, ua.VariantType.Double), ("sample", 0, ua.VariantType.Int64),
                  ("run_id", uuid.uuid4().hex, ua.VariantType.String),
                  ("mode", cfg.start_mode, ua.VariantType.String),
                  ("a_c_cmd", self.applied["a_c"], ua.VariantType.Double),
                  ("a_f_cmd", self.applied["a_f"], ua.VariantType.Double),
                  ("heartbeat", 0, ua.VariantType.UInt32)]
        for name, value, vtype in specs:
            node = await dryer.add_variable(ua.NodeId(f"Dryer.{name}", idx), name,
                                            ua.Variant(value, vtype))
            if name in WRITABLE:
                await node.set_writable()
            self.nodes[name] = node
        self.types = {name: vtype for name, _, vtype in specs}
        server.subscribe_server_callback(CallbackType.PostWrite, self._written)
        self.server = server

    async def _trust(self, server) -> None:
        """Accept only the client certificates of the PKI's trusted/ folder."""
        from asyncua.crypto.truststore import TrustStore
        from asyncua.crypto.validator import CertificateValidator, CertificateValidatorOptions

        store = TrustStore([self.pki.trusted], [])
        await store.load()
        opts = (CertificateValidatorOptions.EXT_VALIDATION | CertificateValidatorOptions.TRUSTED
                | CertificateValidatorOptions.PEER_CLIENT)
        server.set_certificate_validator(CertificateValidator(opts, store))

    # ------------------------------------------------------------- records
    def _open_records(self) -> None:
        out = Path(self.cfg.out)
        out.mkdir(parents=True, exist_ok=True)
        self.commands = AppendCsv(out / "commands.csv", COMMAND_COLUMNS)
        self.writes = AppendCsv(out / "writes.csv", WRITE_COLUMNS)

    def _refused(self, user: str, writes: list) -> None:
        for node_id, value in writes or [("?", None)]:
            self.writes.append({"wall_time": _now().isoformat(), "time_s": SAMPLE_TIME * self.k,
                                "user": user, "tag": node_id.split("Dryer.")[-1],
                                "value": value, "result": "refused"})
        log.warning("refused a write from %s", user)

    async def _written(self, event, dispatcher) -> None:
        if not event.is_external:
            return
        name = user_label(event.user)
        role = self.users.roles.get(name, "")
        ids = {n.nodeid: tag for tag, n in self.nodes.items()}
        for wv, res in zip(event.request_params.NodesToWrite, event.response_params):
            tag = ids.get(wv.NodeId, wv.NodeId.to_string())
            ok = res.is_good()
            if ok and tag in self.writer:
                self.writer[tag], self.writer_role[tag] = name, role
            self.writes.append({"wall_time": _now().isoformat(), "time_s": SAMPLE_TIME * self.k,
                                "user": name, "tag": tag,
                                "value": getattr(wv.Value.Value, "Value", None),
                                "result": "accepted" if ok else res.name})

    # ----------------------------------------------------------------- ticks
    async def _value(self, name):
        return await self.nodes[name].read_value()

    async def _set(self, name, value, stamp, status=ua.StatusCodes.Good) -> None:
        dv = ua.DataValue(ua.Variant(value, self.types[name]), StatusCode=ua.StatusCode(status),
                          SourceTimestamp=stamp, ServerTimestamp=stamp)
        await self.server.write_attribute_value(self.nodes[name].nodeid, dv)

    async def _publish(self, reading: dict, stamp) -> None:
        t = SAMPLE_TIME * self.k
        served = self.faults(t, {n: float(reading[n]) for n in VALUE_TAGS})
        for name, (v, how) in served.items():
            if how == "stale":
                continue
            status = ua.StatusCodes.BadSensorFailure if how == "bad" else ua.StatusCodes.Good
            await self._set(name, v, stamp, status)
        for i in ("a_c", "a_f"):  # the commands in effect (the DCS's outputs)
            await self._set(f"{i}_out", self.applied[i], stamp)
        await self._set("time_s", t, stamp)
        await self._set("sample", self.k, stamp)  # last: a new counter means a whole sample

    def _checked(self, written: dict, mode: str) -> tuple[dict, str]:
        """The commands a DCS applies from the written ones (module docstring, 1)."""
        lim = self.cfg.limits
        out, why = {}, []
        for i in ("a_c", "a_f"):
            v, last = written[i], self.applied[i]
            if mode == "MAN" and self.writer_role[f"{i}_cmd"] == "controller":
                out[i] = last
                why.append("man")
                continue
            if not (isinstance(v, float) and math.isfinite(v) and lim.u_min <= v <= lim.u_max):
                out[i] = last
                why.append("invalid")
                continue
            c = min(max(v, last - lim.du_max), last + lim.du_max)
            if c != v:
                why.append("rate")
            out[i] = c
        return out, ";".join(dict.fromkeys(why))

    async def _tick(self, late: bool) -> bool:
        """One tick (module docstring); False when the run is over."""
        cfg = self.cfg
        stamp = _now()
        mode = await self._value("mode")
        if mode not in MODES:  # a bad write of the mode: the DCS falls back to MAN
            mode = "MAN"
            await self._set("mode", mode, stamp)
        written = {"a_c": await self._value("a_c_cmd"), "a_f": await self._value("a_f_cmd")}
        hb = await self._value("heartbeat")
        if hb != self.heartbeat:
            self.armed = True
            if cfg.scenario_start == "heartbeat":
                self.plant.start_scenario()
            self.heartbeat, self.silent = hb, 0
            if self.tripped and mode == "AUTO":
                self.tripped = False
        elif not late:
            self.silent += 1
        if self.armed and self.silent > cfg.watchdog and mode == "AUTO":
            # the DCS's answer to a dead controller: hold the flaps, hand over to the operator
            mode, self.tripped = "MAN", True
            await self._set("mode", mode, stamp)
            cmd, action = dict(self.applied), "watchdog-hold"
            log.warning("t=%g s: heartbeat silent for %d samples: flaps held, mode MAN",
                        SAMPLE_TIME * self.k, self.silent)
        else:
            cmd, action = self._checked(written, mode)
        idx = self.plant.scenario_index(self.k) if self.plant.offset is not None else None
        row = {"time_s": SAMPLE_TIME * self.k, "sample": self.k,
               "scenario_s": None if idx is None else SAMPLE_TIME * idx,
               "wall_time": stamp.isoformat(),
               "mode": mode, "a_c_written": written["a_c"], "a_f_written": written["a_f"],
               "writer": "|".join(dict.fromkeys(self.writer.values())), "a_c_cmd": cmd["a_c"],
               "a_f_cmd": cmd["a_f"], "action": action, "heartbeat": hb,
               "heartbeat_age": self.silent, "watchdog": int(self.tripped), "late_tick": int(late)}
        reading = self.plant.step(cmd["a_c"], cmd["a_f"])
        self.applied = cmd
        self.k += 1
        row.update({k: reading[k] for k in ("a_c_pos", "a_f_pos", "X_f", "X_f_true", "X_fR")})
        self.commands.append(row)
        # a command not applied as written is set back to what is applied (setpoint tracking)
        for i in ("a_c", "a_f"):
            if written[i] != cmd[i]:
                await self._set(f"{i}_cmd", cmd[i], stamp)
        await self._publish(reading, _now())
        return cfg.duration is None or SAMPLE_TIME * self.k < cfg.duration - 1e-9

    async def run(self) -> int:
        """Serve until stopped (SIGTERM, SIGINT) or ``duration``; returns the exit code."""
        cfg = self.cfg
        if cfg.scenario_start == "now":
            self.plant.start_scenario()
        self._open_records()
        await self._build()
        loop = asyncio.get_running_loop()
        for s in interrupt.SIGNALS:
            loop.add_signal_handler(s, self._on_signal, s)
        async with self.server:
            port = self.server.bserver._server.sockets[0].getsockname()[1]
            url = f"opc.tcp://{cfg.host}:{port}/"
            Path(cfg.out, "endpoint.txt").write_text(url + "\n")
            await self._publish(self.plant.reading, _now())
            print(f"serving the {cfg.plant} plant ({cfg.scenario}, {cfg.actuator} flaps) at "
                  f"{url}, one sample every {cfg.period:g} s; records in {cfg.out}/",
                  flush=True)
            period = cfg.period
            t_next = time.monotonic() + period
            while not self.stopping:
                await asyncio.sleep(max(0.0, t_next - time.monotonic()))
                if self.stopping:
                    break
                now = time.monotonic()
                late = now - t_next > period
                if late:  # stopped or starved: resume from now, no catch-up
                    t_next = now
                t_next += period
                if not await self._tick(late):
                    break
        self.commands.close()
        self.writes.close()
        if self.stop_signal is not None:
            raise interrupt.Interrupted(self.stop_signal)
        return 0

    def _on_signal(self, signum) -> None:
        self.stop_signal = signum
        self.stopping = True

    def stop(self) -> None:
        """End the run at the end of the sample in progress (exit code 0)."""
        self.stopping = True


def resume_point(out: Path) -> dict | None:
    """The end of an earlier record in ``out``: last applied commands, next sample and row.

    A server restarted on its folder carries on from there (:func:`serve`):
    the flaps where the record left them, the plant's and the scenario's
    clocks going on, so that the record of commands has no jump.
    """
    path = Path(out) / "commands.csv"
    try:
        import pandas as pd

        rec = pd.read_csv(path)
    except (FileNotFoundError, ValueError, OSError):
        return None
    rec = rec.dropna(subset=["a_c_cmd", "a_f_cmd"])
    if rec.empty:
        return None
    last = rec.iloc[-1]
    row = None if pd.isna(last["scenario_s"]) else int(round(last["scenario_s"] / SAMPLE_TIME)) + 1
    return {"flaps": (float(last["a_c_cmd"]), float(last["a_f_cmd"])),
            "k0": int(last["sample"]) + 1, "row0": row}


def serve(cfg: ServeConfig, pki: Pki) -> int:
    """Build the plant and serve it (module docstring); returns the exit code.

    With an earlier ``commands.csv`` in ``cfg.out`` the plant resumes where
    it stopped (:func:`resume_point`), at rest at the last applied commands.
    """
    from mdfpyomo.live.plant import ServedPlant

    logging.getLogger("asyncua").setLevel(logging.ERROR)  # its session notices are noise here
    point = resume_point(cfg.out)
    flaps, resume = cfg.start_flaps, None
    if point is not None:
        flaps, resume = point["flaps"], (point["k0"], point["row0"])
        print(f"resuming the record of {cfg.out}/ at sample {point['k0']}, flaps "
              f"{flaps[0]:.2f} / {flaps[1]:.2f} %", flush=True)
    plant = ServedPlant(cfg.plant, cfg.scenario, cfg.seed, cfg.actuator, cfg.params,
                        flaps, resume)
    return asyncio.run(PlantServer(cfg, plant, pki).run())


__all__ = ["ServeConfig", "PlantServer", "serve", "CLIENT_URI"]
