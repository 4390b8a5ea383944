"""Who may do what on the server: user names, roles and the refusal of writes.

- A client that logs in with a user name and password of ``users.toml``
  (:mod:`mdfpyomo.live.certs`) gets its role; a wrong password or an
  unknown name is refused at log-in (BadUserAccessDenied).
- An anonymous client, or one with role ``viewer``, may read, browse and
  subscribe; every write request it sends is refused (BadUserAccessDenied)
  and recorded by the server (:class:`Refusals`).
- ``controller`` and ``operator`` may write the writable tags.

The check runs on every request of every endpoint (asyncua's permission
ruleset), so it holds whatever security mode the channel has.  Neither
the record nor the log ever holds a password.
"""

from __future__ import annotations

import logging

from asyncua import ua
from asyncua.crypto.permission_rules import PermissionRuleset, User, UserRole
from asyncua.server.user_managers import UserManager

from mdfpyomo.live.certs import WRITERS, check_password

log = logging.getLogger("mdfpyomo.live")

_WRITE = ua.NodeId(ua.ObjectIds.WriteRequest_Encoding_DefaultBinary)
_READ_TYPES = {ua.NodeId(i) for i in (
    ua.ObjectIds.CreateSessionRequest_Encoding_DefaultBinary,
    ua.ObjectIds.CloseSessionRequest_Encoding_DefaultBinary,
    ua.ObjectIds.ActivateSessionRequest_Encoding_DefaultBinary,
    ua.ObjectIds.ReadRequest_Encoding_DefaultBinary,
    ua.ObjectIds.BrowseRequest_Encoding_DefaultBinary,
    ua.ObjectIds.BrowseNextRequest_Encoding_DefaultBinary,
    ua.ObjectIds.GetEndpointsRequest_Encoding_DefaultBinary,
    ua.ObjectIds.FindServersRequest_Encoding_DefaultBinary,
    ua.ObjectIds.TranslateBrowsePathsToNodeIdsRequest_Encoding_DefaultBinary,
    ua.ObjectIds.CreateSubscriptionRequest_Encoding_DefaultBinary,
    ua.ObjectIds.ModifySubscriptionRequest_Encoding_DefaultBinary,
    ua.ObjectIds.DeleteSubscriptionsRequest_Encoding_DefaultBinary,
    ua.ObjectIds.CreateMonitoredItemsRequest_Encoding_DefaultBinary,
    ua.ObjectIds.ModifyMonitoredItemsRequest_Encoding_DefaultBinary,
    ua.ObjectIds.DeleteMonitoredItemsRequest_Encoding_DefaultBinary,
    ua.ObjectIds.PublishRequest_Encoding_DefaultBinary,
    ua.ObjectIds.RepublishRequest_Encoding_DefaultBinary,
    ua.ObjectIds.CloseSecureChannelRequest_Encoding_DefaultBinary,
    ua.ObjectIds.SetMonitoringModeRequest_Encoding_DefaultBinary,
    ua.ObjectIds.SetPublishingModeRequest_Encoding_DefaultBinary,
    ua.ObjectIds.RegisterNodesRequest_Encoding_DefaultBinary,
    ua.ObjectIds.UnregisterNodesRequest_Encoding_DefaultBinary,
)}


def user_label(user) -> str:
    """The name a record shows for a session's user (``anonymous`` without one)."""
    if user is None or getattr(user, "role", None) == UserRole.Anonymous or not user.name:
        return "anonymous"
    return user.name


class PasswordUsers(UserManager):
    """Users of a users.toml (name -> role, salted hash).

    An anonymous log-in gets the anonymous role; a user name with a wrong
    password, or an unknown one, gets nothing (the server refuses the log-in).
    """

    def __init__(self, users: dict):
        self.users = users
        self.roles = {}

    def get_user(self, iserver, username=None, password=None, certificate=None):
        if username is None:
            return User(role=UserRole.Anonymous)
        role = check_password(self.users, username, password)
        if role is None:
            log.warning("log-in refused for user %r (wrong password or unknown user)", username)
            return None
        self.roles[username] = role
        return User(role=UserRole.User, name=username)

    def may_write(self, user) -> bool:
        """True for a logged-in user with a writing role."""
        return (user is not None and user.role == UserRole.User
                and self.roles.get(user.name) in WRITERS)


class Refusals(PermissionRuleset):
    """The permission check of every request (module docstring); records refused writes.

    Parameters
    ----------
    users : the user manager that knows the roles.
    record : called with (user label, [(node id, value), ...]) for each refused write.
    """

    def __init__(self, users: PasswordUsers, record):
        self.users = users
        self.record = record

    def check_validity(self, user, action_type_id, body):
        if action_type_id == _WRITE:
            if self.users.may_write(user):
                return True
            self.record(user_label(user), _writes_of(body))
            return False
        return action_type_id in _READ_TYPES


def _writes_of(body) -> list:
    """(node id, value) of a write request's body, read from a copy (best effort)."""
    from asyncua.ua.ua_binary import struct_from_binary

    try:
        params = struct_from_binary(ua.WriteParameters, body.copy())
        return [(n.NodeId.to_string(), getattr(n.Value.Value, "Value", None))
                for n in params.NodesToWrite]
    except Exception:  # a malformed request is refused all the same
        return []
