"""The MHE + NMPC on wall-clock samples against an OPC UA server (``mdfpyomo run``).

Each sample j (every P = 5 s / speed of wall time, locked to the server's
sample counter):

1. **read** every tag in one request as soon as the counter changes; judge
   each value (:mod:`mdfpyomo.live.quality`: status, source timestamp, NaN);
2. **estimate and solve** with the controller of ``mdfpyomo loop``
   (:class:`mdfpyomo.loop.runner.SampleController`: the MHE with its fault
   screen, the NMPC with the method's link), both within the deadline
   (``--deadline`` x P; Ipopt's wall-clock limit): an NMPC that runs late
   fails and sends the next move of its previous plan, never nothing;
3. **write** the commands through the write guard (:mod:`mdfpyomo.live.guard`:
   limits and rate limit from the command in effect) and the heartbeat;
4. **log** the sample: one row per sample appended and flushed to
   ``log.csv`` (:mod:`mdfpyomo.live.csvlog`), a plant log of docs/logs.md
   with the columns :data:`LIVE_COLUMNS` after the schema's.  Row j holds the
   command in effect over [t_j, t_{j+1}) and the positions and measured
   disturbances of that sample, so it is written at sample j + 1.

Modes: in MAN the controller tracks (the MHE runs, the NMPC's last move
follows the commands the DCS holds) and writes only the heartbeat; at
MAN -> AUTO, after a reconnection and after a restart of the plant
(``run_id`` changes) it starts bumplessly: the NMPC is re-initialised at the
flaps' current commands and the last estimates, and the guard's rate limit
counts from the commands in effect.

No new sample within 1.5 P (the server stopped) is a ``stale`` sample, a
failed request a ``lost`` one: the controller holds (writes nothing, the
DCS holds the flaps), reconnects with back-off (P/4 doubling up to 2 P,
at most 10 s) and resumes as above.  The schema columns of such a row hold
the last good values; ``link`` says what happened.  SIGTERM or SIGINT ends
the run at the end of the sample in progress (exit code 143 / 130).
"""

from __future__ import annotations

import asyncio
import datetime
import json
import logging
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from mdfpyomo import interrupt
from mdfpyomo.live.csvlog import AppendCsv
from mdfpyomo.live.guard import GuardLimits, WriteGuard
from mdfpyomo.live.link import Link, LinkDown
from mdfpyomo.live.quality import SAMPLED_TAGS, screen_values, tag_quality
from mdfpyomo.live.tags import INPUT_TAGS, OUTPUT_TAGS
from mdfpyomo.logs import LOG_COLUMNS, SAMPLE_TIME
from mdfpyomo.loop.faults import FAULT_SIGNALS
from mdfpyomo.loop.runner import SampleController, estimate_columns

log = logging.getLogger("mdfpyomo.live")

#: Columns of log.csv after the schema's (docs/deployment.md, "The log").
LIVE_COLUMNS = (["wall_time", "plant_time_s", "sample", "link", "mode", "source", "guard",
                 "late", "complete", "X_fR", "X_f_true", "u_a_c", "u_a_f", "sample_wall_s"]
                + [f"quality_{n}" for n in OUTPUT_TAGS + INPUT_TAGS + ("X_fR",)]
                + [f"flag_{s}" for s in FAULT_SIGNALS]
                + ["X0_hat", "gamma1_hat", "K_f_hat", "K_T_hat", "X_bias_hat", "tau_hat",
                   "T_t_hat", "X_f_hat", "X_fs", "T_ins", "u_s_a_c", "u_s_a_f", "nmpc_ok",
                   "nmpc_wall_s", "nmpc_ipopt_s", "nmpc_iter", "mhe_ok", "mhe_wall_s",
                   "mhe_ipopt_s", "mhe_iter"])


@dataclass(frozen=True)
class RunConfig:
    """A live run.

    Attributes
    ----------
    url : the server.
    out : the run folder (log.csv, run.json).
    speed : the server's speed-up (P = 5 s / speed); None: from the server's
        ``period_s`` tag (wall seconds per sample) when the tag map has it, else 1.
    deadline : fraction of P for reading, estimating and solving.
    duration : stop after this many samples x 5 s (None: until a signal).
    security : ``encrypt`` or ``sign``.
    user : OPC UA user name.
    progress : print a line every minute of samples.
    """

    url: str
    out: Path
    speed: float | None = None
    deadline: float = 0.8
    duration: float | None = None
    security: str = "encrypt"
    user: str = "controller"
    progress: bool = True

    @property
    def period(self) -> float:
        """Wall time of one sample, s (5 s when the speed comes from the server)."""
        return SAMPLE_TIME / (self.speed or 1.0)


def _now_iso() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat()


class LiveRun:
    """The controller loop of one live run (module docstring)."""

    def __init__(self, cfg: RunConfig, loop_cfg, params, tags, pki, password: str):
        self.cfg, self.loop_cfg, self.params, self.tags = cfg, loop_cfg, params, tags
        self.P = P = cfg.period   # wall time of one sample, s (from the server when unknown)
        self.link = Link(cfg.url, tags, pki, cfg.user, password, cfg.security,
                         timeout=min(max(0.4 * P, 0.2), 2.0))
        self.ctrl = SampleController(loop_cfg, params)
        self.limits = GuardLimits.of(loop_cfg.nmpc)
        self.guard = None
        self.stop_signal = None
        self.stopping = False
        self.j = 0                    # client sample
        self.heartbeat = 0
        self.last_sample = None       # server counter of the last fresh sample
        self.run_id = None
        self.last_good = {}
        self.estimates = None
        self.transition = False       # the next AUTO sample starts bumplessly
        self.need_start = False       # the last start failed: start at the next sample
        self.first_solve = True       # the first sample warms the NMPC up (_warm_up)
        self.mode = "?"               # the last mode read
        self.reinit = False           # the next AUTO sample restarts the NMPC (after MAN, a restart)
        self.pending = None           # row j - 1, waiting for the inputs of its sample
        self.retry_at = 0.0
        self.connecting = None        # the connection attempt in progress
        self.backoff = P / 4
        self.counts = {"samples": 0, "fresh": 0, "stale": 0, "lost": 0, "reconnects": 0,
                       "restarts": 0, "late": 0, "guarded": 0, "man": 0}
        out = Path(cfg.out)
        out.mkdir(parents=True, exist_ok=True)
        self.log = AppendCsv(out / "log.csv", list(LOG_COLUMNS) + LIVE_COLUMNS)

    # --------------------------------------------------------------- link
    async def _ensure_link(self) -> bool:
        """True when connected; else starts (or checks) a connection attempt in the
        background, so that the samples go on while it waits."""
        if self.link.client is not None:
            return True
        task = self.connecting
        if task is None:
            if time.monotonic() >= self.retry_at:
                self.connecting = asyncio.ensure_future(self.link.connect())
            return False
        if not task.done():
            return False
        self.connecting = None
        exc = task.exception()
        if exc is not None:
            log.warning("%s; next try in %.2g s", exc, self.backoff)
            self.retry_at = time.monotonic() + self.backoff
            self.backoff = min(2 * self.backoff, 2 * self.P, 10.0)
            return False
        self.backoff = self.P / 4
        self.counts["reconnects"] += self.counts["samples"] > 0
        self.transition = True
        if self.cfg.progress:
            print(f"  connected to {self.cfg.url} as {self.cfg.user!r} "
                  f"({self.cfg.security})", file=sys.stderr, flush=True)
        return True

    async def _next(self, due: float):
        """Wait for a new sample until ``due`` (monotonic); (kind, Sample or None)."""
        P = self.P
        poll = max(0.01, min(0.1, P / 25))
        while not self.stopping:
            if await self._ensure_link():
                try:
                    counter = await self.link.read_counter()
                    if counter != self.last_sample:
                        return "fresh", await self.link.read()
                except LinkDown as exc:
                    log.warning("t=%g s: link lost (%s)", SAMPLE_TIME * self.j, exc)
                    self.retry_at = time.monotonic()
            left = due - time.monotonic()
            if left <= 0:
                return ("stale" if self.link.client is not None else "lost"), None
            await asyncio.sleep(min(poll, left))
        return "stop", None

    # ------------------------------------------------------------- sample
    def _judge(self, s):
        """Quality of every numeric tag, screened outputs and held inputs."""
        P = self.P
        stamp = s.data["sample"].SourceTimestamp
        quality = {n: tag_quality(dv, stamp if n in SAMPLED_TAGS else None, P)
                   for n, dv in s.data.items() if n not in ("mode", "run_id")}
        numeric = {n: s.values[n] for n in OUTPUT_TAGS + INPUT_TAGS
                   + ("X_fR", "a_c_cmd", "a_f_cmd", "X_f_true") if n in s.values}
        outputs, held = screen_values(numeric, quality, self.last_good)
        return quality, outputs, held

    def _complete_pending(self, held: dict | None, read_back: dict | None) -> None:
        """Write row j - 1 with the inputs of its sample (held values when unknown)."""
        row = self.pending
        if row is None:
            return
        if held is not None:
            for n in INPUT_TAGS:
                if held.get(n) is not None:
                    row[n] = held[n]
            row["complete"] = True
        if read_back is not None:  # the command the DCS applied over the sample
            for i in ("a_c", "a_f"):
                if read_back[i] is not None and math.isfinite(read_back[i]):
                    row[f"{i}_cmd"] = read_back[i]
        self.log.append(row)
        self.pending = None

    def _row(self, kind: str, s, quality: dict, outputs: dict, mode: str) -> dict:
        lg = self.last_good
        row = {"time_s": SAMPLE_TIME * self.j, "wall_time": _now_iso(), "link": kind,
               "mode": mode, "complete": False,
               **{n: lg.get(n) for n in INPUT_TAGS},
               **{n: (outputs[n] if outputs.get(n) is not None and math.isfinite(outputs[n])
                      else lg.get(n)) for n in OUTPUT_TAGS},
               "X_fR": lg.get("X_fR"), "X_f_true": lg.get("X_f_true"),
               "a_c_cmd": self.guard.u_last["a_c"] if self.guard else None,
               "a_f_cmd": self.guard.u_last["a_f"] if self.guard else None}
        if s is not None:
            row.update({"plant_time_s": s.values.get("time_s"), "sample": s.values.get("sample")})
            row.update({f"quality_{n}": quality.get(n, "")
                        for n in OUTPUT_TAGS + INPUT_TAGS + ("X_fR",)})
        return row

    def _start(self, s, outputs, held) -> bool:
        """Start (or restart) the estimator at this sample; False if it cannot be used."""
        need = [n for n in INPUT_TAGS if held.get(n) is None]
        need += [n for n in OUTPUT_TAGS if outputs.get(n) is None or not math.isfinite(outputs[n])]
        read_back = {i: held.get(f"{i}_cmd") for i in ("a_c", "a_f")}
        if need or any(v is None for v in read_back.values()):
            log.warning("cannot start on this sample: %s not usable", ", ".join(need) or "commands")
            return False
        self.ctrl.start({**{n: held[n] for n in INPUT_TAGS}, **outputs}, read_back)
        self.guard = WriteGuard(self.limits, read_back)
        self.run_id = s.values.get("run_id")
        self.need_start = False
        return True

    async def _sample(self, kind: str, s) -> bool:
        """Run client sample j; False when nothing was logged (not started yet)."""
        t0 = time.perf_counter()
        deadline = t0 + self.cfg.deadline * self.P
        self.counts["samples"] += 1
        self.counts[kind] += 1
        quality, outputs, held = ({}, {}, None) if s is None else self._judge(s)
        read_back = None
        mode = self.mode if s is None else "?"   # a held sample: the last mode known
        if s is not None:
            read_back = {i: held.get(f"{i}_cmd") for i in ("a_c", "a_f")}
            mode = s.values.get("mode") if s.values.get("mode") in ("MAN", "AUTO") else "?"
            self.mode = mode
            restart = self.run_id is not None and s.values.get("run_id") != self.run_id
            if self.guard is None or restart or self.need_start:
                self._complete_pending(None, None)
                if not self._start(s, outputs, held):
                    self.last_sample = s.values.get("sample")
                    if self.guard is None:
                        return False
                    self.pending = self._row("unusable", s, quality, outputs, mode)
                    self.need_start = True  # try the start again at the next sample
                    self.transition = self.reinit = True
                    return True
                if self.first_solve:
                    self._warm_up(outputs, held, read_back)
                    self.last_sample = s.values.get("sample")
                    return False
                if restart:
                    self.counts["restarts"] += 1
                    kind = "restart"
                    self.transition = self.reinit = True
                    log.warning("the plant restarted (new run_id): estimator restarted")
            else:
                self._complete_pending(held, read_back)
                gap = int(s.values.get("sample", 0)) - int(self.last_sample or 0)
                for _ in range(max(0, min(gap - 1, 24))):  # plant samples this link missed
                    self.ctrl.mhe.update({o: None for o in OUTPUT_TAGS},
                                         {**self.ctrl.positions, **self.ctrl.measured})
                self.ctrl.observe({n: held[n] for n in INPUT_TAGS})
            self.last_sample = s.values.get("sample")
        else:
            self._complete_pending(None, None)
            self.transition = True
        row = self._row(kind, s, quality, outputs, mode)
        command = None
        if s is not None:
            X_fR = held.get("X_fR")
            if mode == "AUTO" and X_fR is not None:
                if self.transition:
                    self._bumpless(read_back)
                r_m, r, cmd = self.ctrl.step(self.j, outputs, X_fR, deadline=deadline)
                command, why = self.guard(cmd, read_back)
                late = not r.success and (time.perf_counter() >= deadline - 0.01
                                          or "time" in r.stats.message.lower())
                row.update({"source": "nmpc" if r.success else "shifted-plan",
                            "guard": why, "late": late, "u_a_c": r.decision["a_c"],
                            "u_a_f": r.decision["a_f"], **estimate_columns(r_m, r, self.params),
                            **{f"flag_{f}": r_m.flags.get(f, "") for f in FAULT_SIGNALS}})
                self.counts["late"] += late
                self.counts["guarded"] += bool(why)
                self.estimates = r_m.estimates
                if command is None:
                    row["source"] = "none"
            else:
                # MAN (or no set point): track, write only the heartbeat
                r_m = self.ctrl.mhe.update(outputs, {**self.ctrl.positions, **self.ctrl.measured})
                self.estimates = r_m.estimates
                self.ctrl.u_prev = {i: (read_back[i] if read_back[i] is not None
                                        else self.ctrl.u_prev[i]) for i in ("a_c", "a_f")}
                self.guard.u_last = self.guard.reference(read_back)
                self.transition = self.reinit = True
                self.counts["man"] += 1
                row.update({"source": "track", "X0_hat": r_m.estimates["X0"],
                            "X_f_hat": r_m.state["X_f"], "mhe_ok": r_m.success,
                            **{f"flag_{f}": r_m.flags.get(f, "") for f in FAULT_SIGNALS}})
            if command is not None:
                row["a_c_cmd"], row["a_f_cmd"] = command["a_c"], command["a_f"]
            self.heartbeat += 1
            try:
                await self.link.write(command, self.heartbeat)
            except LinkDown as exc:
                log.warning("t=%g s: write failed (%s)", SAMPLE_TIME * self.j, exc)
                row["link"] = "write-failed"
                self.transition = True
                # the command may not have arrived: in effect is the one read this sample
                self.guard.u_last = self.guard.reference(read_back)
                row["a_c_cmd"], row["a_f_cmd"] = self.guard.u_last["a_c"], self.guard.u_last["a_f"]
        else:
            row["source"] = "hold"
            if self.link.client is not None:  # stale: the server answers, say we are alive
                self.heartbeat += 1
                try:
                    await self.link.write(None, self.heartbeat)
                except LinkDown:
                    pass
        row["sample_wall_s"] = time.perf_counter() - t0
        self.pending = row
        return True

    def _warm_up(self, outputs: dict, held: dict, read_back: dict) -> None:
        """The first solve, on the first sample, sent nowhere: it builds the NMPC's warm
        start (a steady state and ~20 Ipopt iterations, often longer than a sample at
        accelerated time).  The run proper starts at the next sample, with the heartbeat,
        so that its first command reaches the plant in the sample it was computed for."""
        ctrl = self.ctrl
        if held.get("X_fR") is not None:
            ctrl.step(self.j, outputs, held["X_fR"])
        ctrl.u_prev = dict(read_back)
        link = getattr(ctrl.nmpc, "link", None)
        if getattr(link, "state", None) is not None:
            link.state = None  # nothing was sent: the link's memory starts at rest
        for w in (ctrl.windup or {}).values():  # the external windup (18): nothing sent either
            w.reset()
        self.first_solve = False

    def _bumpless(self, read_back: dict) -> None:
        """Start the NMPC from the commands in effect and the last estimates.

        After a gap in which the DCS held exactly what the controller last sent
        (a lost link, a frozen server), the controller carries on as it was: its
        last move, its plan and its link's memory still describe the flaps, and
        restarting them would kick a sticky flap.  Otherwise (MAN, a restarted
        plant, other commands in effect) it starts again from the commands in effect.
        """
        held = all(read_back[i] is not None and abs(read_back[i] - self.guard.u_last[i]) <= 1e-9
                   for i in ("a_c", "a_f"))
        if held and not self.reinit:
            self.transition = False
            return
        self.reinit = False
        ctrl = self.ctrl
        u0 = {i: (read_back[i] if read_back[i] is not None else self.guard.u_last[i])
              for i in ("a_c", "a_f")}
        ctrl.u_prev = dict(u0)
        self.guard.u_last = dict(u0)
        nmpc = ctrl.nmpc
        if self.estimates is not None and hasattr(nmpc, "initialise"):
            nmpc.initialise(ctrl.positions, ctrl.measured, self.estimates)
        link = getattr(nmpc, "link", None)
        if getattr(link, "state", None) is not None:
            # a link with a memory of what it sent (the MPC-aware windup's (21)) starts
            # again at rest at the commands in effect, as at the start of a run: what it
            # remembers may never have reached the flaps
            link.state = None
        self.transition = False

    # ---------------------------------------------------------------- run
    async def run(self) -> int:
        cfg = self.cfg
        P = self.P
        loop = asyncio.get_running_loop()
        for s in interrupt.SIGNALS:
            loop.add_signal_handler(s, self._on_signal, s)
        n_max = None if cfg.duration is None else int(round(cfg.duration / SAMPLE_TIME))
        due = time.monotonic() + 3 * P
        wall0 = time.perf_counter()
        waiting = False
        try:
            while not self.stopping and (n_max is None or self.j < n_max):
                kind, s = await self._next(due)
                if kind == "stop":
                    break
                if kind == "fresh" and cfg.speed is None:
                    P = self._server_period(s, P)
                if (kind == "fresh" or self.guard is not None) and await self._sample(kind, s):
                    self.j += 1
                elif self.guard is None and cfg.progress and not waiting:
                    print(f"  waiting for {cfg.url} ...", file=sys.stderr, flush=True)
                    waiting = True
                now = time.monotonic()
                due = now + 1.5 * P if kind == "fresh" else now + P
                if cfg.progress and self.j and self.j % 60 == 0 and kind == "fresh":
                    print(f"  t = {SAMPLE_TIME * self.j:6.0f} s, X_f {s.values.get('X_f'):.2f} % "
                          f"(set point {s.values.get('X_fR'):.2f}), mode "
                          f"{s.values.get('mode')}, wall {time.perf_counter() - wall0:.0f} s",
                          file=sys.stderr, flush=True)
        finally:
            if self.connecting is not None:
                self.connecting.cancel()
            self._complete_pending(None, None)
            self.log.close()
            await self.link.close()
            self._summary()
        if self.stop_signal is not None:
            raise interrupt.Interrupted(self.stop_signal)
        return 0

    def _server_period(self, s, P: float) -> float:
        """Take the sample period from the server's ``period_s`` tag (speed not given)."""
        v = s.values.get("period_s")
        if isinstance(v, float) and math.isfinite(v) and 0.005 <= v <= 500 and v != self.P:
            self.P = v
            self.link.timeout = min(max(0.4 * v, 0.2), 2.0)
            self.backoff = v / 4
            if self.cfg.progress:
                print(f"  the server samples every {v:g} s", file=sys.stderr, flush=True)
        return self.P

    def _on_signal(self, signum) -> None:
        self.stop_signal = signum
        self.stopping = True

    def stop(self) -> None:
        """End the run at the end of the sample in progress (exit code 0)."""
        self.stopping = True

    def _summary(self) -> None:
        from mdfpyomo.atomic import replacing

        data = {"url": self.cfg.url, "method": self.loop_cfg.method,
                "period_s": self.P, "speed": SAMPLE_TIME / self.P,
                "deadline": self.cfg.deadline, "user": self.cfg.user,
                "security": self.cfg.security, "tags": self.tags.path, **self.counts}
        with replacing(Path(self.cfg.out) / "run.json") as tmp:
            Path(tmp).write_text(json.dumps(data, indent=2) + "\n")


def quiet_library_logs() -> None:
    """asyncua's own warnings (session timeouts, closed channels) at ERROR only."""
    logging.getLogger("asyncua").setLevel(logging.ERROR)


def run_live(cfg: RunConfig, loop_cfg, params, tags, pki, password: str) -> int:
    """Build the controller and run it (module docstring); returns the exit code."""
    quiet_library_logs()

    async def main():
        return await LiveRun(cfg, loop_cfg, params, tags, pki, password).run()

    return asyncio.run(main())
