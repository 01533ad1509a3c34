"""OPC UA security of the virtual DCS server, as the standard says (asyncua subclasses, no patches).

* **Channels** (:class:`DcsProcessor`): an OpenSecureChannel is answered with an ERR message and
  the socket closed, never left unanswered, for a security policy that is not offered
  (``BadSecurityPolicyRejected``), a security mode not offered with that policy
  (``BadSecurityModeRejected``) and, on a secured policy, a client certificate that is not in
  ``server/trusted/``, expired or unreadable (``BadSecurityChecksFailed``; the certificate is
  copied to ``server/rejected/<sha1>.der``). A None channel is for discovery only on a secured
  server: CreateSession/ActivateSession on it get ``BadSecurityPolicyRejected``.
* **Trust list** (:class:`TrustList`): re-read at the next OpenSecureChannel after any file in
  ``trusted/`` changed (no restart).
* **User tokens** (:class:`SecuredServer`, :class:`DcsInternalServer`): the UserName token policy is
  the channel's security policy; a password not encrypted with it (RSA-OAEP, the server nonce
  appended) is refused ``BadIdentityTokenInvalid``.
* **Roles** (:class:`WritePolicy`): ``gateway`` may write the gateway's nodes (RemoteOut,
  Heartbeat, the advisory tags), ``read-only`` nothing. A write to a node nobody may write
  answers ``BadNotWritable``, to a writable node the user's role may not write
  ``BadUserAccessDenied``.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import socket
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from struct import unpack_from
from typing import Any, cast

from asyncua import Server, ua
from asyncua.common.utils import ServiceError
from asyncua.crypto import uacrypto
from asyncua.crypto.permission_rules import User, UserRole
from asyncua.crypto.security_policies import SecurityPolicy, SecurityPolicyNone
from asyncua.crypto.truststore import TrustStore
from asyncua.server.address_space import AttributeService
from asyncua.server.binary_server_asyncio import BinaryServer, OPCUAProtocol
from asyncua.server.internal_server import InternalServer
from asyncua.server.uaprocessor import UaProcessor
from asyncua.server.user_managers import UserManager
from asyncua.ua.ua_binary import struct_from_binary, uatcp_to_binary

from hrsg_core.config import ConfigError
from hrsg_virtual_dcs.pki import check_password

ROLE_GATEWAY = "gateway"
ROLE_READ_ONLY = "read-only"
ROLES: tuple[str, ...] = (ROLE_GATEWAY, ROLE_READ_ONLY)
#: Most certificates kept in ``rejected/`` (a flood of new ones is not stored).
MAX_REJECTED = 200
_SESSION_SERVICES = (ua.NodeId(ua.Int32(ua.ObjectIds.CreateSessionRequest_Encoding_DefaultBinary)),
                     ua.NodeId(ua.Int32(ua.ObjectIds.ActivateSessionRequest_Encoding_DefaultBinary)))
#: Password encryption algorithms accepted in a UserName token (RSA-OAEP; never RSA 1.5).
_PASSWORD_DECRYPT = {
    "http://www.w3.org/2001/04/xmlenc#rsa-oaep": uacrypto.decrypt_rsa_oaep,
    "http://opcfoundation.org/UA/security/rsa-oaep-sha2-256": uacrypto.decrypt_rsa_oaep_sha256,
}
_log = logging.getLogger("hrsg_virtual_dcs.security")
_INTERNAL_USER = User(role=UserRole.Admin)


def _status(code: int) -> ua.StatusCode:
    return ua.StatusCode(ua.UInt32(code))


class _DropUntrustedTraceback(logging.Filter):
    """asyncua's TrustStore logs an untrusted certificate with a traceback; the server logs one
    line itself (:meth:`TrustList.check`)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith("Not trusted certificate used")


logging.getLogger("asyncua.crypto.truststore").addFilter(_DropUntrustedTraceback())


@dataclass
class DcsUser(User):
    """An authenticated client user with its virtual-DCS role (:data:`ROLES`)."""

    dcs_role: str = ROLE_READ_ONLY


def load_users(path: Path) -> dict[str, dict[str, str]]:
    """users.json: ``{name: {salt, hash, rounds, role}}`` (role default ``gateway``)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(path, "(file)", f"cannot be read as JSON ({exc})") from None
    if not isinstance(doc, Mapping) or not doc:
        raise ConfigError(path, "(file)", "must map at least one user name to its record")
    users: dict[str, dict[str, str]] = {}
    for name, rec in doc.items():
        if not isinstance(rec, Mapping) or not {"salt", "hash", "rounds"} <= set(rec):
            raise ConfigError(path, name, "must be {salt, hash, rounds[, role]} "
                                          "(hrsg dcs-pki init writes it)")
        role = rec.get("role", ROLE_GATEWAY)
        if role not in ROLES:
            raise ConfigError(path, f"{name}.role", f"must be one of {list(ROLES)}, got {role!r}")
        users[str(name)] = {**{k: str(v) for k, v in rec.items()}, "role": role}
    return users


class PasswordUsers(UserManager):
    """User name + password against users.json PBKDF2 records; anything else is refused."""

    def __init__(self, users_file: Path) -> None:
        self.users = load_users(users_file)

    def get_user(self, iserver: Any, username: str | None = None, password: str | None = None,
                 certificate: Any = None) -> User | None:
        rec = self.users.get(username or "")
        if rec is not None and password and check_password(rec, password):
            return DcsUser(role=UserRole.User, name=username, dcs_role=rec["role"])
        return None


class AnonymousGateway(UserManager):
    """Unsecured server (tests only): every client is an anonymous ``gateway`` user."""

    def get_user(self, iserver: Any, username: str | None = None, password: str | None = None,
                 certificate: Any = None) -> User | None:
        return DcsUser(role=UserRole.User, name="anonymous", dcs_role=ROLE_GATEWAY)


class WritePolicy:
    """Which client may write which node (module docstring, Roles)."""

    def __init__(self) -> None:
        self.by_role: dict[str, set[ua.NodeId]] = {r: set() for r in ROLES}
        #: every node some role may write (kept with :meth:`allow`)
        self.writable: set[ua.NodeId] = set()

    def allow(self, role: str, nodes: Iterable[ua.NodeId]) -> None:
        """Let ``role`` write ``nodes``."""
        added = set(nodes)
        self.by_role[role].update(added)
        self.writable.update(added)

    def refusal(self, nodeid: ua.NodeId, attribute: int, user: User) -> int | None:
        """The StatusCode refusing this write for ``user``, None if it may go ahead."""
        if attribute != ua.AttributeIds.Value or nodeid not in self.writable:
            return ua.StatusCodes.BadNotWritable
        role = user.dcs_role if isinstance(user, DcsUser) else None
        if role is None or nodeid not in self.by_role[role]:
            return ua.StatusCodes.BadUserAccessDenied
        return None


class DcsAttributeService(AttributeService):
    """asyncua's attribute service with :class:`WritePolicy` for every client write."""

    def __init__(self, aspace: Any, policy: WritePolicy) -> None:
        super().__init__(aspace)
        self.policy = policy

    async def write(self, params: ua.WriteParameters,
                    user: User = _INTERNAL_USER) -> list[ua.StatusCode]:
        if user.role == UserRole.Admin:          # the server's own internal session
            return await super().write(params, user)
        out: list[ua.StatusCode] = []
        for item in params.NodesToWrite:
            if item.NodeId not in self._aspace:
                out.append(_status(ua.StatusCodes.BadNodeIdUnknown))
                continue
            code = self.policy.refusal(item.NodeId, item.AttributeId, user)
            if code is not None:
                out.append(_status(code))
                continue
            out += await super().write(ua.WriteParameters(NodesToWrite=[item]), user)
        return out


class TrustList:
    """``server/trusted/`` as an asyncua TrustStore, re-read when its files change; refused
    client certificates go to ``rejected/`` beside it."""

    def __init__(self, trusted: Path) -> None:
        self.trusted, self.rejected = trusted, trusted.parent / "rejected"
        self.store = TrustStore([trusted], [])
        self._seen: tuple[tuple[str, int, int], ...] | None = None
        self.reloads = 0

    def _fingerprint(self) -> tuple[tuple[str, int, int], ...]:
        try:
            entries = [(e.name, e.stat().st_mtime_ns, e.stat().st_size)
                       for e in os.scandir(self.trusted) if e.is_file()]
        except OSError:
            return ()
        return tuple(sorted(entries))

    async def refresh(self) -> None:
        """Reload the store if a file in ``trusted/`` was added, removed or changed."""
        seen = self._fingerprint()
        if seen != self._seen:
            await self.store.load()
            if self._seen is not None:
                self.reloads += 1
                _log.warning("trust list %s reloaded (%d files)", self.trusted, len(seen))
            self._seen = seen

    async def check(self, der: bytes | None) -> bool:
        """True if the (leaf) certificate ``der`` is trusted and within its validity; else the
        certificate is copied to ``rejected/`` and False."""
        await self.refresh()
        cert = None
        try:
            cert = uacrypto.x509_from_der(der) if der else None
        except ValueError:
            cert = None
        if cert is not None:
            now = datetime.now(UTC)
            if (cert.not_valid_before_utc <= now <= cert.not_valid_after_utc
                    and self.store.validate(cert)):
                return True
        self._reject(uacrypto.der_from_x509(cert) if cert is not None else (der or b""))
        subject = cert.subject.rfc4514_string() if cert is not None else "(unreadable)"
        _log.warning("refused client certificate %s (not trusted, copied to %s)", subject,
                     self.rejected)
        return False

    def _reject(self, der: bytes) -> None:
        if not der:
            return
        try:
            self.rejected.mkdir(parents=True, exist_ok=True)
            target = self.rejected / f"{hashlib.sha1(der).hexdigest()}.der"  # noqa: S324
            if not target.exists() and len(os.listdir(self.rejected)) < MAX_REJECTED:
                target.write_bytes(der)
        except OSError as exc:
            _log.warning("cannot store the refused certificate in %s: %s", self.rejected, exc)


class _ChannelRefused(Exception):
    def __init__(self, code: int, reason: str) -> None:
        super().__init__(reason)
        self.code, self.reason = code, reason


class DcsInternalServer(InternalServer):
    """asyncua's internal server with the role-checked attribute service and the channel rules
    the :class:`DcsProcessor` applies (``offered``, ``trust``, ``secured``)."""

    def __init__(self, policy: WritePolicy) -> None:
        super().__init__()
        self.attribute_service = DcsAttributeService(self.aspace, policy)
        self.offered: set[tuple[str, ua.MessageSecurityMode]] = set()
        self.trust: TrustList | None = None
        self.secured = False

    def decrypt_user_token(self, isession: Any, token: ua.UserNameIdentityToken) -> tuple[str, str]:
        """(user, password) of a token encrypted with the channel's policy (module docstring)."""
        if not self.secured:
            user, password = super().decrypt_user_token(isession, token)
            return user, password
        decrypt = _PASSWORD_DECRYPT.get(token.EncryptionAlgorithm or "")
        if decrypt is None or not token.Password:
            raise ServiceError(ua.StatusCodes.BadIdentityTokenInvalid)
        try:
            raw = decrypt(self.private_key, token.Password)
        except ValueError:
            raise ServiceError(ua.StatusCodes.BadIdentityTokenInvalid) from None
        nonce = isession.nonce or b""
        (n,) = unpack_from("<I", raw)
        if n < len(nonce) or len(raw) < 4 + n or raw[4 + n - len(nonce):4 + n] != nonce:
            raise ServiceError(ua.StatusCodes.BadIdentityTokenInvalid)
        return token.UserName, raw[4:4 + n - len(nonce)].decode("utf-8")


class DcsProcessor(UaProcessor):
    """Per connection: asyncua's processor with the channel rules of the module docstring."""

    iserver: DcsInternalServer

    def _refuse(self, code: int, reason: str) -> None:
        err = ua.ErrorMessage(_status(code), ua.String(reason))
        self._transport.write(uatcp_to_binary(cast(Any, ua.MessageType.Error), err))
        _log.warning("refused a secure channel from %s: %s (%s)", self.name,
                     _status(code).name, reason)

    async def _check_open(self, header: Any, body: Any) -> None:
        hdr = struct_from_binary(ua.AsymmetricAlgorithmHeader, body.copy(header.body_size))
        uri = hdr.SecurityPolicyURI
        if uri == SecurityPolicyNone.URI:
            return                                   # discovery (or the insecure server)
        if uri not in {u for u, _ in self.iserver.offered}:
            raise _ChannelRefused(ua.StatusCodes.BadSecurityPolicyRejected,
                                  f"security policy {uri} is not offered")
        trust = self.iserver.trust
        if trust is not None and not await trust.check(hdr.SenderCertificate):
            raise _ChannelRefused(ua.StatusCodes.BadSecurityChecksFailed, "security checks failed")

    async def process(self, header: Any, body: Any) -> bool:
        try:
            if header.MessageType == ua.MessageType.SecureOpen and not self._connection.is_open():
                await self._check_open(header, body)
            return bool(await super().process(header, body))
        except _ChannelRefused as refused:
            self._refuse(refused.code, refused.reason)
            return False

    def open_secure_channel(self, algohdr: Any, seqhdr: Any, body: Any) -> None:
        if not self._connection.is_open():
            request = struct_from_binary(ua.OpenSecureChannelRequest, body.copy())
            pair = (algohdr.SecurityPolicyURI, request.Parameters.SecurityMode)
            none_pair = (SecurityPolicyNone.URI, ua.MessageSecurityMode.None_)
            if pair != none_pair and pair not in self.iserver.offered:
                raise _ChannelRefused(ua.StatusCodes.BadSecurityModeRejected,
                                      f"security mode {pair[1].name} is not offered with "
                                      f"{pair[0]}")
        super().open_secure_channel(algohdr, seqhdr, body)

    async def _process_message(self, typeid: Any, requesthdr: Any, seqhdr: Any,
                               body: Any) -> Any:
        if (self.iserver.secured and typeid in _SESSION_SERVICES
                and self._connection.security_policy.URI == SecurityPolicyNone.URI):
            _log.warning("refused a session on an unsecured channel from %s", self.name)
            raise ServiceError(ua.StatusCodes.BadSecurityPolicyRejected)
        return await super()._process_message(typeid, requesthdr, seqhdr, body)


class _DcsProtocol(OPCUAProtocol):
    def connection_made(self, transport: Any) -> None:
        super().connection_made(transport)
        if self.processor is not None:               # accepted: our processor instead
            self.processor = DcsProcessor(self.iserver, self.transport, self.limits)
            self.processor.set_policies(self.policies)


class _DcsBinaryServer(BinaryServer):
    def _make_protocol(self) -> OPCUAProtocol:
        return _DcsProtocol(iserver=self.iserver, policies=self._policies, clients=self.clients,
                            closing_tasks=self.closing_tasks, limits=self.limits)


class SecuredServer(Server):
    """asyncua Server with the virtual DCS's security (module docstring)."""

    iserver: DcsInternalServer

    def __init__(self, policy: WritePolicy) -> None:
        super().__init__(iserver=DcsInternalServer(policy))

    def _set_endpoints(self, policy: type[SecurityPolicy], mode: ua.MessageSecurityMode,
                       level: int) -> None:
        super()._set_endpoints(policy, mode, level)
        if mode != ua.MessageSecurityMode.None_:
            self.iserver.offered.add((policy.URI, mode))
            for token in self.iserver.endpoints[-1].UserIdentityTokens:
                if token.TokenType == ua.UserTokenType.UserName:
                    token.SecurityPolicyUri = policy.URI

    async def start(self) -> None:
        """Listen on the endpoint (asyncua's start with :class:`DcsProcessor`); an OSError
        (port in use, address not available) propagates without a log record."""
        if self.iserver.certificate is not None:
            uacrypto.check_certificate(self.iserver.certificate, self._application_uri,
                                       socket.gethostname())
        await self._setup_server_nodes()
        await self.iserver.start()
        try:
            host, port = self._get_bind_socket_info()
            self.bserver = _DcsBinaryServer(self.iserver, host, port, self.limits)  # type: ignore[arg-type]
            self.bserver.set_policies(self._policies)
            await self.bserver.start()
        except BaseException:
            await self.iserver.stop()
            self.bserver = None
            raise
