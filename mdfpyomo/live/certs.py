"""Certificates and users of the OPC UA link (``mdfpyomo certs``).

A PKI folder holds (docs/deployment.md, "Security"):

=========================  ====================================================
``server_cert.der``        the server's self-signed application certificate
``server_key.pem``         its private key (mode 0600)
``client_cert.der``        the controller's application certificate
``client_key.pem``         its private key (mode 0600)
``trusted/``               client certificates the server accepts
``users.toml``             the server's users: role and a salted PBKDF2-SHA256
                           hash of each password (no password)
``NAME.toml``              the credentials of user NAME for its client (mode 0600)
=========================  ====================================================

Roles: ``controller`` and ``operator`` may write the command, mode and
heartbeat tags; ``viewer`` (like an anonymous client) may only read.
Certificates use RSA 2048 and SHA-256, as Basic256Sha256 requires, with
the application URI and the host names in their subject alternative names.
No function here prints or returns a password except :func:`read_credentials`.
"""

from __future__ import annotations

import datetime
import hashlib
import hmac
import ipaddress
import os
import secrets
import shutil
import socket
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path

#: Application URIs of the two sides (in their certificates).
SERVER_URI = "urn:mdfpyomo:dryer:server"
CLIENT_URI = "urn:mdfpyomo:controller"
#: Roles that may write.
WRITERS = ("controller", "operator")
ROLES = WRITERS + ("viewer",)
#: The user ``mdfpyomo certs`` makes for the controller.
DEFAULT_USER = "controller"
#: Environment variables: the PKI folder, and a password (instead of a credentials file).
PKI_ENV = "MDFPYOMO_PKI"
PASSWORD_ENV = "MDFPYOMO_OPCUA_PASSWORD"
_ITERATIONS = 200_000


class PkiError(ValueError):
    """A PKI folder or user that cannot be used; one line, never a password."""


@dataclass(frozen=True)
class Pki:
    """The files of a PKI folder (module docstring)."""

    root: Path

    @property
    def server_cert(self) -> Path:
        return self.root / "server_cert.der"

    @property
    def server_key(self) -> Path:
        return self.root / "server_key.pem"

    @property
    def client_cert(self) -> Path:
        return self.root / "client_cert.der"

    @property
    def client_key(self) -> Path:
        return self.root / "client_key.pem"

    @property
    def trusted(self) -> Path:
        return self.root / "trusted"

    @property
    def users(self) -> Path:
        return self.root / "users.toml"

    def credentials(self, user: str) -> Path:
        """The credentials file of ``user``."""
        return self.root / f"{user}.toml"

    def complete(self) -> bool:
        """True when every file of a PKI is there."""
        return all(p.exists() for p in (self.server_cert, self.server_key, self.client_cert,
                                        self.client_key, self.trusted, self.users))


def default_pki() -> Path:
    """``$MDFPYOMO_PKI``, else ``~/.mdfpyomo/pki``."""
    env = os.environ.get(PKI_ENV)
    return Path(env) if env else Path.home() / ".mdfpyomo" / "pki"


def _certificate(uri: str, hosts: tuple[str, ...], days: int, server: bool):
    """A self-signed RSA 2048 / SHA-256 application certificate and its key (PEM bytes, DER bytes)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import rsa
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    key = rsa.generate_private_key(public_exponent=65537, key_size=2048)
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "mdfpyomo " + uri.split(":")[-1]),
                      x509.NameAttribute(NameOID.ORGANIZATION_NAME, "mdfpyomo")])
    alt = [x509.UniformResourceIdentifier(uri)]
    for h in hosts:
        try:
            alt.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            alt.append(x509.DNSName(h))
    now = datetime.datetime.now(datetime.timezone.utc)
    usage = [ExtendedKeyUsageOID.SERVER_AUTH if server else ExtendedKeyUsageOID.CLIENT_AUTH]
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=days))
            .add_extension(x509.SubjectAlternativeName(alt), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, content_commitment=True,
                                         key_encipherment=True, data_encipherment=True,
                                         key_agreement=False, key_cert_sign=False,
                                         crl_sign=False, encipher_only=False,
                                         decipher_only=False), critical=True)
            .add_extension(x509.ExtendedKeyUsage(usage), critical=False)
            .sign(key, hashes.SHA256()))
    pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                            serialization.NoEncryption())
    return pem, cert.public_bytes(serialization.Encoding.DER)


def _write_private(path: Path, data: bytes) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def hash_password(password: str, salt: bytes | None = None,
                  iterations: int = _ITERATIONS) -> dict:
    """The users.toml entry of a password: salt, PBKDF2-HMAC-SHA256 hash, iterations."""
    salt = salt or secrets.token_bytes(16)
    digest = hashlib.pbkdf2_hmac("sha256", password.encode(), salt, iterations)
    return {"salt": salt.hex(), "hash": digest.hex(), "iterations": iterations}


def _users_text(users: dict) -> str:
    lines = ["# Users of the OPC UA server (mdfpyomo certs): role and password hash, no password.",
             "# Roles: controller and operator may write commands, mode and heartbeat; "
             "viewer may read.", ""]
    for name, e in users.items():
        lines += [f"[users.{name}]", f'role = "{e["role"]}"', f'salt = "{e["salt"]}"',
                  f'hash = "{e["hash"]}"', f'iterations = {int(e["iterations"])}', ""]
    return "\n".join(lines)


def load_users(path: Path) -> dict:
    """users.toml -> name -> entry; a :class:`PkiError` for a bad file."""
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise PkiError(f"{path}: no such users file (make one with `mdfpyomo certs`)") from None
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise PkiError(f"{path}: cannot read the users file ({exc})") from None
    users = data.get("users", {})
    for name, e in users.items():
        for key in ("role", "salt", "hash", "iterations"):
            if key not in e:
                raise PkiError(f"{path}: [users.{name}] {key}: missing")
        if e["role"] not in ROLES:
            raise PkiError(f"{path}: [users.{name}] role: {e['role']!r} is not one of "
                           f"{', '.join(ROLES)}")
    return users


def check_password(users: dict, name: str | None, password: str | None) -> str | None:
    """The role of ``name`` when ``password`` is its password, else None (constant time)."""
    e = users.get(name or "")
    if e is None or password is None:
        return None
    digest = hashlib.pbkdf2_hmac("sha256", password.encode(), bytes.fromhex(e["salt"]),
                                 int(e["iterations"]))
    return e["role"] if hmac.compare_digest(digest.hex(), e["hash"]) else None


def add_user(pki: Pki, name: str, role: str, password: str | None = None) -> Path:
    """Add (or replace) user ``name`` with ``role``; its credentials go to ``NAME.toml`` (0600).

    The password is ``password``, else ``$MDFPYOMO_OPCUA_PASSWORD``, else a
    random one.  Returns the credentials file.
    """
    if role not in ROLES:
        raise PkiError(f"--role {role!r}: use {', '.join(ROLES)}")
    if not name.replace("_", "").replace("-", "").isalnum():
        raise PkiError(f"--user {name!r}: use letters, digits, - and _")
    password = password or os.environ.get(PASSWORD_ENV) or secrets.token_urlsafe(24)
    users = load_users(pki.users) if pki.users.exists() else {}
    users[name] = {"role": role, **hash_password(password)}
    tmp = pki.users.with_suffix(".toml.tmp")
    tmp.write_text(_users_text(users), encoding="utf-8")
    os.replace(tmp, pki.users)
    cred = pki.credentials(name)
    _write_private(cred, (f'# credentials of OPC UA user {name} (keep private)\n'
                          f'user = "{name}"\npassword = "{password}"\n').encode())
    return cred


def read_credentials(pki: Pki, user: str) -> tuple[str, str]:
    """(user, password) for a client: ``$MDFPYOMO_OPCUA_PASSWORD``, else ``NAME.toml``."""
    env = os.environ.get(PASSWORD_ENV)
    if env:
        return user, env
    path = pki.credentials(user)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise PkiError(f"{path}: no credentials for user {user!r} (set {PASSWORD_ENV} or "
                       f"run `mdfpyomo certs --out {pki.root} --user {user}`)") from None
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
        raise PkiError(f"{path}: cannot read the credentials file") from None
    if not isinstance(data.get("password"), str):
        raise PkiError(f"{path}: no password entry")
    return user, data["password"]


def make_pki(root: Path, hosts: tuple[str, ...] = (), days: int = 365,
             user: str = DEFAULT_USER) -> Pki:
    """Make a complete PKI folder at ``root`` (which must not exist yet); returns it.

    The folder is made under a temporary name and renamed into place, so a
    server and a client that make it at the same time end with one of them.
    """
    root = Path(root)
    hosts = tuple(dict.fromkeys(hosts + ("localhost", "127.0.0.1", socket.gethostname())))
    root.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{root.name}.", dir=root.parent))
    try:
        p = Pki(tmp)
        key, cert = _certificate(SERVER_URI, hosts, days, server=True)
        _write_private(p.server_key, key)
        p.server_cert.write_bytes(cert)
        key, cert = _certificate(CLIENT_URI, hosts, days, server=False)
        _write_private(p.client_key, key)
        p.client_cert.write_bytes(cert)
        p.trusted.mkdir()
        shutil.copy(p.client_cert, p.trusted / "client_cert.der")
        add_user(p, user, "controller")
        os.chmod(tmp, 0o700)
        try:
            os.rename(tmp, root)
        except OSError:
            if not Pki(root).complete():
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return Pki(root)


def ensure_pki(root: Path | None = None) -> tuple[Pki, bool]:
    """The PKI at ``root`` (default :func:`default_pki`), made if absent; (pki, made)."""
    root = Path(root) if root is not None else default_pki()
    pki = Pki(root)
    if pki.complete():
        return pki, False
    if root.exists() and any(root.iterdir()):
        raise PkiError(f"{root}: not a complete PKI folder (missing files); make one with "
                       f"`mdfpyomo certs --out {root}`")
    if root.exists():
        root.rmdir()
    return make_pki(root), True
