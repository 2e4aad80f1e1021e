"""The link's session and authentication.

Both message types end with `int64_t session` and `byte mac[32]`: the sender's session
(a random 63-bit id drawn when it starts) and HMAC-SHA256, with the link's pre-shared
key, of every byte of the encoded message before the mac (fingerprint, all fields,
the session). Without a key the mac is all zero and not checked: a rehearsal works
as before, the sessions still tell two senders apart, but anyone can forge them.

The key: the contents of the file named by --key-file or by the environment variable
DREAMER_LINK_KEY_FILE, or else the value of DREAMER_LINK_KEY (at least 16 bytes,
surrounding white space stripped). The same key on both ends and in link-status.

Session binding (the receivers):
  robot side   obeys one controller session: the first whose command it accepts.
               A command of another session is rejected (foreign_session) while the
               bound one is alive (a valid command within the robot's watchdog
               time); once the bound session has been silent that long, a new
               session binds (a restarted controller), its sequence starting afresh.
  controller   follows one robot session the same way; a new session after the
               bound one has been silent for the controller's watchdog time is a
               robot restart (re-synchronised at once).
A rejected `unauthenticated` or `foreign_session` message means a second sender on
the channel: the receiver raises its second_source alarm (for SECOND_SOURCE_HOLD s
after the last one), and the robot reports it in every status.
"""

import hashlib
import hmac
import os
import secrets
import struct

from dreamer_drake.hardware.messages import MessageError

KEY_ENV = "DREAMER_LINK_KEY"
KEY_FILE_ENV = "DREAMER_LINK_KEY_FILE"
MIN_KEY_BYTES = 16
MAC_BYTES = 32
SECOND_SOURCE_HOLD = 1.0  # s
ALARM_REASONS = ("unauthenticated", "foreign_session")
_TAIL = 8 + MAC_BYTES  # session + mac


def load_key(path: str | None = None, environ=None) -> bytes | None:
    """The pre-shared key (module docstring), or None when none is given. Raises
    ValueError (one line) for a file that cannot be read or a key that is too short."""
    environ = os.environ if environ is None else environ
    path = path or environ.get(KEY_FILE_ENV) or None
    if path:
        try:
            with open(path, "rb") as f:
                key = f.read().strip()
        except OSError as e:
            raise ValueError(f"link key file {path}: {e.strerror}") from None
        where = f"link key file {path}"
    elif environ.get(KEY_ENV):
        key = environ[KEY_ENV].strip().encode()
        where = f"${KEY_ENV}"
    else:
        return None
    if len(key) < MIN_KEY_BYTES:
        raise ValueError(f"{where}: {len(key)} bytes, at least {MIN_KEY_BYTES} needed "
                         "(e.g. `python -c 'import secrets; print(secrets.token_hex(32))'`)")
    return key


def new_session_id() -> int:
    """A random session id in [1, 2^63)."""
    return secrets.randbits(63) or 1


def session_of(data: bytes) -> int:
    """The session field of an encoded message (either type; raises for a packet
    shorter than the tail)."""
    return struct.unpack_from(">q", data, len(data) - _TAIL)[0]


class Session:
    """This end's session: Sign(msg) -> the bytes to publish (session id set, mac
    computed); Verify(data) -> MessageError or None. Picklable (the watchdog process
    signs with it too)."""

    def __init__(self, key: bytes | None, session_id: int | None = None):
        self.key = key
        self.id = new_session_id() if session_id is None else int(session_id)

    @property
    def authenticated(self) -> bool:
        return self.key is not None

    def Describe(self) -> str:
        """One line for the start-up banner."""
        if self.key is None:
            return (f"no link key (${KEY_ENV} / ${KEY_FILE_ENV} / --key-file): messages "
                    f"are NOT authenticated, anyone on the LCM network can forge them "
                    f"(a rehearsal only); session {self.id:016x}")
        return f"link authenticated (HMAC-SHA256, pre-shared key); session {self.id:016x}"

    def Mac(self, body: bytes) -> bytes:
        return hmac.new(self.key, body, hashlib.sha256).digest()

    def Sign(self, msg) -> bytes:
        msg.session = self.id
        msg.mac = bytes(MAC_BYTES)
        data = msg.encode()
        if self.key is None:
            return data
        body = data[:-MAC_BYTES]
        mac = self.Mac(body)
        msg.mac = mac
        return body + mac

    __call__ = Sign

    def Verify(self, data: bytes):
        """None when data carries a valid mac (always, without a key), else the
        MessageError (unauthenticated)."""
        if self.key is None:
            return None
        if len(data) < _TAIL + 8:
            return MessageError("unauthenticated", f"{len(data)} bytes: no room for a mac")
        if not hmac.compare_digest(data[-MAC_BYTES:], self.Mac(bytes(data[:-MAC_BYTES]))):
            return MessageError("unauthenticated", "the mac does not match the link key")
        return None


class SessionBinding:
    """One receiver's binding to the sender's session (module docstring). Pure
    bookkeeping on the receiver's clock: Check(session, now) -> (MessageError or None,
    rebound); Accepted(session, now) after the message passed every other check;
    Alarm(now) -> whether a second source was seen in the last SECOND_SOURCE_HOLD s."""

    def __init__(self, rebind_after: float):
        self.rebind_after = float(rebind_after)
        self.bound = None  # the session obeyed
        self.bound_time = None  # when its newest accepted message arrived
        self.rebinds = 0
        self.second_source_time = None
        self.second_source_count = 0

    def Check(self, session: int, now: float):
        if self.bound is None or session == self.bound:
            return None, False
        if self.bound_time is not None and now - self.bound_time <= self.rebind_after:
            return MessageError("foreign_session", f"session {session & (2**64 - 1):016x}"
                                f", obeying {self.bound & (2**64 - 1):016x}"), False
        return None, True

    def Accepted(self, session: int, now: float) -> None:
        if session != self.bound:
            if self.bound is not None:
                self.rebinds += 1
            self.bound = session
        self.bound_time = now

    def Rejected(self, reason: str, now: float) -> None:
        if reason in ALARM_REASONS:
            self.second_source_time = now
            self.second_source_count += 1

    def Alarm(self, now: float) -> bool:
        return self.second_source_time is not None and \
            now - self.second_source_time <= SECOND_SOURCE_HOLD


__all__ = ["KEY_ENV", "KEY_FILE_ENV", "Session", "SessionBinding", "load_key",
           "new_session_id", "session_of", "SECOND_SOURCE_HOLD", "ALARM_REASONS"]
