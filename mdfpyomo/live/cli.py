"""The ``serve``, ``run`` and ``certs`` commands: their parsers and what they run.

``mdfpyomo.cli`` registers them with :func:`add_parsers`.  A bad option, tag
map, PKI folder or fault is one line ``mdfpyomo: error: ...`` with exit
code 2 (:class:`LiveUsageError`); SIGTERM or SIGINT ends ``serve`` and
``run`` at the end of a sample with exit code 143 / 130.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mdfpyomo.loop.methods import METHODS
from mdfpyomo.options import add_out, add_quiet, add_seed, number
from mdfpyomo.parameters import ParameterError
from mdfpyomo.paths import input_file

#: Files ``serve`` writes into its --out folder.
SERVE_FILES = ("commands.csv", "writes.csv", "endpoint.txt")
#: Files ``run`` writes into its --out folder.
RUN_FILES = ("log.csv", "run.json")


class LiveUsageError(ParameterError):
    """A user error of serve, run or certs; one line (never a password), exit code 2."""


def _speed(text: str) -> float:
    value = number(text)
    if not 0.01 <= value <= 1000:
        raise argparse.ArgumentTypeError(f"the speed must be within 0.01..1000, got {value:g}")
    return value


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"a port is 0..65535, got {value}")
    return value


def _add_pki(p, side: str) -> None:
    p.add_argument("--pki", metavar="DIR", default=None,
                   help="certificates and users (made by `mdfpyomo certs`; default "
                        "$MDFPYOMO_PKI, else ~/.mdfpyomo/pki, made on first use)"
                   + ("; the server reads server_cert.der, server_key.pem, trusted/ and "
                      "users.toml" if side == "server" else
                      "; the client reads client_cert.der, client_key.pem, server_cert.der "
                      "and USER.toml (or the password in $MDFPYOMO_OPCUA_PASSWORD)"))


def add_parsers(sub) -> None:
    """Add ``serve``, ``run`` and ``certs`` to the sub-command parsers ``sub``."""
    _add_serve(sub)
    _add_run(sub)
    _add_certs(sub)


def _add_serve(sub) -> None:
    p = sub.add_parser(
        "serve", help="serve the plant as an OPC UA server on wall-clock time",
        description="Serve the PDE plant (or the grey-box model) as an OPC UA server on "
                    "wall-clock time, one sample every 5 s / --speed: measured outputs with "
                    "source timestamps and status codes, the flap commands and the mode "
                    "(MAN/AUTO) as writable tags, the controller's heartbeat with a watchdog. "
                    "Records every command in OUT/commands.csv and every write in "
                    "OUT/writes.csv (docs/deployment.md).")
    p.add_argument("--plant", choices=("pde", "model"), default="pde",
                   help="the independent PDE plant or the grey-box model (default pde)")
    p.add_argument("--scenario", choices=("steps", "noise", "noise-paper"), default="steps",
                   help="disturbance and set-point scenario, as `loop` (default steps)")
    add_seed(p, "the scenario (as `loop --seed`)")
    p.add_argument("--actuator", choices=("sticky", "perfect"), default="sticky",
                   help="the flaps: sticky (model (1), the plant's f_s) or perfect (default "
                        "sticky; `loop --method perfect` runs perfect flaps)")
    p.add_argument("--speed", type=_speed, default=1.0, metavar="F",
                   help="run F times faster than real time: a sample every 5/F s (default 1)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=_port, required=True, metavar="P",
                   help="TCP port (0: any free one, written to OUT/endpoint.txt)")
    p.add_argument("--watchdog", type=int, default=4, metavar="N",
                   help="heartbeat silent for more than N samples: hold the flaps, mode MAN "
                        "(default 4)")
    p.add_argument("--scenario-start", choices=("heartbeat", "now"), default="heartbeat",
                   help="when the scenario's clock starts: at the controller's first heartbeat "
                        "(default: a test's steps come at the same time after the "
                        "controller's start as in `loop`) or now")
    p.add_argument("--start-mode", choices=("AUTO", "MAN"), default="AUTO",
                   help="mode at start (default AUTO: the controller may write)")
    p.add_argument("--security", choices=("both", "encrypt", "sign"), default="both",
                   help="secured endpoints: Basic256Sha256 SignAndEncrypt and Sign (both, "
                        "default), or one of them")
    p.add_argument("--no-anonymous", action="store_true",
                   help="no endpoint without security: refuse anonymous clients altogether "
                        "(default: anonymous clients may read, never write)")
    _add_pki(p, "server")
    p.add_argument("--duration", type=number, default=None, metavar="S",
                   help="stop after S s of plant time (default: until SIGTERM / Ctrl-C)")
    p.add_argument("--fault", action="append", default=[], metavar="KIND:TAG:START_S:DURATION_S",
                   help="a fault on a served tag (repeatable): KIND nan, frozen, stale or bad; "
                        "TAG X_f, T_in, T_out, F_in, a_c_pos, a_f_pos, q_f, T_amb, W_amb, "
                        "T_hot or X_fR; times in plant seconds")
    p.add_argument("--params", metavar="FILE.toml", type=input_file("parameter file"),
                   help="model parameters of --plant model (default nominal.toml)")
    p.add_argument("--start-flaps", metavar="A_C,A_F", default=None,
                   help="start at rest at these flap openings, %% (default: the resting point "
                        "of the first set point, as `loop`; its search takes 10-60 s)")
    add_out(p, "DIR", "server record folder", folder=True, files=SERVE_FILES)
    add_quiet(p)
    p.set_defaults(func=_run_serve)


def _run_serve(args) -> int:
    from mdfpyomo.live.certs import PkiError, ensure_pki
    from mdfpyomo.live.server import ServeConfig, serve
    from mdfpyomo.live.tag_faults import parse_tag_fault
    from mdfpyomo.loop.faults import FaultError

    if args.watchdog < 1:
        raise LiveUsageError(f"--watchdog must be at least 1 sample, got {args.watchdog}")
    if args.duration is not None and args.duration < 5:
        raise LiveUsageError(f"--duration must be at least 5 s, got {args.duration:g}")
    start = None
    if args.start_flaps is not None:
        try:
            start = tuple(number(v) for v in args.start_flaps.split(","))
        except argparse.ArgumentTypeError:
            start = ()
        if len(start) != 2 or not all(5.0 <= v <= 100.0 for v in start):
            raise LiveUsageError(f"--start-flaps {args.start_flaps!r}: expected A_C,A_F "
                                 f"within 5..100 %")
    try:
        faults = tuple(parse_tag_fault(t) for t in args.fault)
        pki, made = ensure_pki(args.pki)
    except (FaultError, PkiError) as exc:
        raise LiveUsageError(str(exc)) from None
    if made:
        print(f"made certificates and user 'controller' in {pki.root}/ (mdfpyomo certs)")
    cfg = ServeConfig(plant=args.plant, scenario=args.scenario, seed=args.seed,
                      actuator=args.actuator, speed=args.speed, host=args.host, port=args.port,
                      watchdog=args.watchdog, start_mode=args.start_mode,
                      security=args.security, anonymous_read=not args.no_anonymous,
                      pki=pki.root, out=Path(args.out), duration=args.duration, faults=faults,
                      params=args.params, scenario_start=args.scenario_start,
                      start_flaps=start)
    return serve(cfg, pki)


def _add_run(sub) -> None:
    p = sub.add_parser(
        "run", help="run MHE + NMPC on a live plant through OPC UA",
        description="Run the MHE + NMPC of `loop` on wall-clock samples against an OPC UA "
                    "server: read, estimate, solve and write within each sample; a write "
                    "guard (limits, rate limit), bumpless MAN/AUTO, reconnection, the fault "
                    "screen of `loop`. Appends every sample to OUT/log.csv, a plant log that "
                    "`mdfpyomo fit` reads (docs/deployment.md).")
    p.add_argument("--connect", required=True, metavar="opc.tcp://HOST:PORT",
                   help="the OPC UA server")
    p.add_argument("--tags", metavar="TAGS.toml", type=input_file("tag map"), default=None,
                   help="tag map: the package's names -> node ids (default "
                        "data/opcua/tags.toml, the map of `mdfpyomo serve`)")
    p.add_argument("--method", choices=tuple(METHODS), default="mpc-windup",
                   help="the controller, a method of `loop` (default mpc-windup: the "
                        "stiction-aware one; `loop --help` lists them)")
    p.add_argument("--params", metavar="FIT.toml", type=input_file("parameter file"),
                   help="controller model parameters (default: data/parameters/fitted_pde.toml, "
                        "as `loop`)")
    p.add_argument("--estimator", choices=("offset-free", "paper"), default="offset-free",
                   help="the MHE, as `loop --estimator` (default offset-free)")
    p.add_argument("--speed", type=_speed, default=None, metavar="F",
                   help="the server's speed-up: a sample every 5/F s (default: the server's "
                        "period_s tag when the tag map has it, as `mdfpyomo serve` does, "
                        "else 1)")
    p.add_argument("--deadline", type=number, default=0.8, metavar="FRACTION",
                   help="read, estimate and solve within this fraction of the sample; a solve "
                        "that runs late sends the shifted plan (default 0.8: 4 s of 5 s)")
    p.add_argument("--duration", type=number, default=None, metavar="S",
                   help="stop after S s (samples x 5 s; default: until SIGTERM / Ctrl-C)")
    p.add_argument("--security", choices=("encrypt", "sign"), default="encrypt",
                   help="Basic256Sha256 SignAndEncrypt (default) or Sign")
    p.add_argument("--user", default="controller",
                   help="OPC UA user name (default controller); the password comes from "
                        "$MDFPYOMO_OPCUA_PASSWORD or PKI/USER.toml, never the command line")
    _add_pki(p, "client")
    add_out(p, "DIR", "run folder", folder=True, files=RUN_FILES)
    add_quiet(p)
    p.set_defaults(func=_run_run)


def _run_run(args) -> int:
    from mdfpyomo.live.certs import PkiError, ensure_pki, read_credentials
    from mdfpyomo.live.tags import TagError, load_tags

    if not 0.1 <= args.deadline <= 0.95:
        raise LiveUsageError(f"--deadline must be within 0.1..0.95, got {args.deadline:g}")
    if not args.connect.startswith("opc.tcp://"):
        raise LiveUsageError(f"--connect {args.connect!r}: expected opc.tcp://HOST:PORT")
    if args.duration is not None and args.duration < 5:
        raise LiveUsageError(f"--duration must be at least 5 s, got {args.duration:g}")
    try:
        tags = load_tags(args.tags)
        pki, _ = ensure_pki(args.pki)
        user, password = read_credentials(pki, args.user)
    except (TagError, PkiError) as exc:
        raise LiveUsageError(str(exc)) from None
    from mdfpyomo.estimation.mhe import MHEConfig
    from mdfpyomo.live.client import RunConfig, run_live
    from mdfpyomo.loop.runner import LoopConfig
    from mdfpyomo.parameters import DEFAULT_CONTROLLER_PARAMS, load_parameters

    params = load_parameters(args.params or DEFAULT_CONTROLLER_PARAMS)
    loop_cfg = LoopConfig(method=args.method, progress=not args.quiet,
                          mhe=MHEConfig.named(args.estimator))
    cfg = RunConfig(url=args.connect, out=Path(args.out), speed=args.speed,
                    deadline=args.deadline, duration=args.duration, security=args.security,
                    user=user, progress=not args.quiet)
    return run_live(cfg, loop_cfg, params, tags, pki, password)


def _add_certs(sub) -> None:
    p = sub.add_parser(
        "certs", help="make the OPC UA certificates and users",
        description="Make a PKI folder for `serve` and `run`: self-signed Basic256Sha256 "
                    "application certificates of the server and the controller (RSA 2048, "
                    "SHA-256), the server's trusted/ folder, users.toml (password hashes) and "
                    "USER.toml (the client's credentials, mode 0600). With --add-user, add a "
                    "user to an existing folder. No password is printed.")
    p.add_argument("--out", required=True, metavar="DIR", help="the PKI folder")
    p.add_argument("--host", action="append", default=[], metavar="NAME",
                   help="host name or address of the server in its certificate (repeatable; "
                        "localhost, 127.0.0.1 and this host are always in)")
    p.add_argument("--days", type=int, default=365, help="validity, days (default 365)")
    p.add_argument("--add-user", metavar="NAME", default=None,
                   help="add user NAME to an existing folder; its password is "
                        "$MDFPYOMO_OPCUA_PASSWORD or a random one, written to DIR/NAME.toml")
    p.add_argument("--role", choices=("controller", "operator", "viewer"), default="controller",
                   help="role of --add-user (default controller; operator also writes, "
                        "viewer only reads)")
    p.set_defaults(func=_run_certs)


def _run_certs(args) -> int:
    from mdfpyomo.live.certs import Pki, PkiError, add_user, make_pki

    root = Path(args.out)
    try:
        if args.add_user:
            pki = Pki(root)
            if not pki.complete():
                raise PkiError(f"{root}: not a PKI folder; make one first with "
                               f"`mdfpyomo certs --out {root}`")
            cred = add_user(pki, args.add_user, args.role)
            print(f"added user {args.add_user!r} ({args.role}) to {pki.users}; "
                  f"credentials in {cred}")
            return 0
        if args.days < 1:
            raise PkiError(f"--days must be at least 1, got {args.days}")
        if root.exists() and any(root.iterdir()):
            raise PkiError(f"{root}: exists and is not empty; choose a new folder")
        if root.exists():
            root.rmdir()
        pki = make_pki(root, tuple(args.host), args.days)
    except PkiError as exc:
        raise LiveUsageError(str(exc)) from None
    print(f"wrote {pki.root}/: server_cert.der, server_key.pem, client_cert.der, "
          f"client_key.pem, trusted/, users.toml, controller.toml (user 'controller')")
    return 0
