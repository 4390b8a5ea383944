"""The controller's OPC UA connection: connect securely, read a sample, write the commands.

One :class:`Link` is one client session: Basic256Sha256 with Sign or
SignAndEncrypt, the controller's application certificate, the server's
certificate from the PKI folder, and a user name with its password.  Every
request has a timeout of a fraction of the sample, so that a server that
stops answering (frozen, killed) is noticed within the sample; any failure
raises :class:`LinkDown` and the caller reconnects.  No message here holds
the password.
"""

from __future__ import annotations

import asyncio
import logging
from dataclasses import dataclass

from asyncua import Client, ua
from asyncua.crypto.security_policies import SecurityPolicyBasic256Sha256

from mdfpyomo.live.certs import CLIENT_URI, Pki

log = logging.getLogger("mdfpyomo.live")


class LinkDown(Exception):
    """The connection failed or timed out; the message says how, never with a password."""


@dataclass
class Sample:
    """One read of every tag: raw values and DataValues by name."""

    values: dict
    data: dict


class Link:
    """One session with the server (module docstring).

    Parameters
    ----------
    url : ``opc.tcp://HOST:PORT``.
    tags : the :class:`~mdfpyomo.live.tags.TagMap`.
    pki : the PKI folder.
    user, password : the OPC UA user.
    security : ``encrypt`` (SignAndEncrypt) or ``sign``.
    timeout : seconds per read or write once connected.
    connect_timeout : seconds for the whole connection (the secure channel's
        RSA handshake and the password check take a while on a busy machine).
    """

    def __init__(self, url: str, tags, pki: Pki, user: str, password: str,
                 security: str = "encrypt", timeout: float = 2.0, connect_timeout: float = 10.0):
        self.url, self.tags, self.pki = url, tags, pki
        self.user, self._password = user, password
        self.security = security
        self.timeout = timeout
        self.connect_timeout = connect_timeout
        self.client = None

    async def connect(self) -> None:
        """Open the session; :class:`LinkDown` on failure."""
        client = Client(self.url, timeout=self.connect_timeout)
        client.application_uri = CLIENT_URI
        client.set_user(self.user)
        client.set_password(self._password)
        mode = (ua.MessageSecurityMode.SignAndEncrypt if self.security == "encrypt"
                else ua.MessageSecurityMode.Sign)
        try:
            await client.set_security(SecurityPolicyBasic256Sha256, str(self.pki.client_cert),
                                      str(self.pki.client_key),
                                      server_certificate=str(self.pki.server_cert), mode=mode)
            await asyncio.wait_for(client.connect(), timeout=self.connect_timeout)
        except ua.uaerrors.BadUserAccessDenied:
            await self._drop(client)
            raise LinkDown(f"{self.url}: the server refused user {self.user!r} (wrong password "
                           f"or not a user there)") from None
        except Exception as exc:  # any failure to connect is a link that is down
            await self._drop(client)
            raise LinkDown(f"{self.url}: cannot connect ({type(exc).__name__}: "
                           f"{_safe(exc, self._password)})") from None
        ns = await client.get_namespace_index(self.tags.namespace) if self.tags.namespace else 2
        if ns != 2:
            log.info("namespace %s has index %d on this server", self.tags.namespace, ns)
        self.client = client
        self.read_nodes = {n: client.get_node(i) for n, i in self.tags.read.items()}
        self.write_nodes = {n: client.get_node(i) for n, i in self.tags.write.items()}
        self.counter = self.read_nodes["sample"]

    async def _drop(self, client) -> None:
        """Close the socket first (a frozen server would not answer a polite close), then
        let the library stop its tasks."""
        try:
            client.disconnect_socket()
        except Exception:  # the socket is gone either way
            pass
        try:
            await asyncio.wait_for(client.disconnect(), timeout=0.2)
        except (Exception, asyncio.TimeoutError):
            pass

    async def close(self) -> None:
        """Close the session (best effort)."""
        if self.client is not None:
            client, self.client = self.client, None
            await self._drop(client)

    async def _call(self, coro):
        if self.client is None:
            raise LinkDown("not connected")
        try:
            return await asyncio.wait_for(coro, timeout=self.timeout)
        except (Exception, asyncio.TimeoutError) as exc:
            await self.close()
            raise LinkDown(f"{type(exc).__name__}: {_safe(exc, self._password)}") from None

    async def read_counter(self):
        """The sample counter's value."""
        return await self._call(self.counter.read_value())

    async def read(self) -> Sample:
        """Every read tag in one request."""
        names = list(self.read_nodes)
        dvs = await self._call(self.client.read_attributes([self.read_nodes[n] for n in names]))
        data = dict(zip(names, dvs))
        values = {n: (dv.Value.Value if dv.Value is not None else None) for n, dv in data.items()}
        return Sample(values=values, data=data)

    async def write(self, command: dict | None, heartbeat: int) -> None:
        """Write the commands (unless None) and the heartbeat in one request."""
        nodes = [self.write_nodes["heartbeat"]]
        dvs = [ua.DataValue(ua.Variant(heartbeat % 2**32, ua.VariantType.UInt32))]
        if command is not None:
            for i in ("a_c", "a_f"):
                nodes.append(self.write_nodes[f"{i}_cmd"])
                dvs.append(ua.DataValue(ua.Variant(float(command[i]), ua.VariantType.Double)))
        results = await self._call(self.client.uaclient.write_attributes(
            [n.nodeid for n in nodes], dvs, ua.AttributeIds.Value))
        bad = [r for r in results if not r.is_good()]
        if bad:
            raise LinkDown(f"the server refused the write ({bad[0].name})")


def _safe(exc, password: str) -> str:
    """The exception's text without the password (should a library ever echo it)."""
    text = str(exc).splitlines()[0] if str(exc) else ""
    return text.replace(password, "***") if password else text
