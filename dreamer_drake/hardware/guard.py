"""Guarded decoding of the link's raw bytes: a packet that is not a well-formed
message of the expected type never raises out of a receiver, it becomes a rejection
with a reason.

decode_bytes(cls, data) returns the message or raises MessageError with reason
  bad_fingerprint  the 8-byte type fingerprint is not cls's (another type, another
                   version of the definition, or not LCM at all)
  malformed        too short for its fields, a count that does not fit the bytes,
                   or bytes left over after the last field

GuardedSerializer is the SerializerInterface that the LcmSubscriberSystems of both
ends use instead of pydrake's PySerializer: every packet is stored as a Received
message (a subclass of the expected type with a serial number, so that each packet
is new exactly once, whatever its sequence field says, and, for a packet that did
not decode, the MessageError, which messages.decode_status / decode_command raise
again); the decoders then count it by reason like any other rejected message.
"""

import io
import itertools
import struct

from pydrake.common.value import AbstractValue
from pydrake.systems.lcm import SerializerInterface

from dreamer_drake.hardware.lcmtypes import dreamer_command_t, dreamer_status_t
from dreamer_drake.hardware.messages import MessageError

_serials = itertools.count(1)


def decode_bytes(cls, data: bytes):
    """The message of type cls in data; raises MessageError (bad_fingerprint,
    malformed)."""
    data = bytes(data)
    if len(data) < 8:
        raise MessageError("malformed", f"{len(data)} bytes, shorter than a fingerprint")
    if data[:8] != cls._get_packed_fingerprint():
        raise MessageError("bad_fingerprint", f"fingerprint {data[:8].hex()} is not "
                           f"{cls.__name__}'s {cls._get_packed_fingerprint().hex()}")
    buf = io.BytesIO(data)
    buf.seek(8)
    try:
        msg = cls._decode_one(buf)
    except (struct.error, ValueError, OverflowError, MemoryError) as e:
        raise MessageError("malformed", f"{len(data)} bytes do not decode as "
                           f"{cls.__name__}: {e}") from None
    left = len(data) - buf.tell()
    if left:
        raise MessageError("malformed", f"{left} bytes after the last field of "
                           f"{cls.__name__}")
    return msg


def _same(self, memo=None):
    return self  # never mutated after it is received


def _received_class(base):
    class Received(base):
        __slots__ = ("error", "serial")
        __copy__ = _same
        __deepcopy__ = _same

        def __init__(self, message=None, error: MessageError | None = None):
            super().__init__()
            if message is not None:
                for name in base.__slots__:
                    object.__setattr__(self, name, getattr(message, name))
            self.error = error
            self.serial = next(_serials)
    Received.__name__ = Received.__qualname__ = "Received_" + base.__name__
    Received.__doc__ = (f"A {base.__name__} as received: its fields (the defaults when it "
                        "did not decode), `error` (the MessageError of a packet that did not "
                        "decode, else None) and `serial` (one per packet received).")
    return Received


ReceivedStatus = _received_class(dreamer_status_t)
ReceivedCommand = _received_class(dreamer_command_t)
RECEIVED = {dreamer_status_t: ReceivedStatus, dreamer_command_t: ReceivedCommand}


def received(cls, data: bytes, check=None):
    """The Received message of a packet: decoded, or carrying the MessageError of why
    not (check(data) first, when given). Never raises."""
    try:
        error = check(data) if check is not None else None
        if error is not None:
            return RECEIVED[cls](error=error)
        return RECEIVED[cls](decode_bytes(cls, data))
    except MessageError as e:
        return RECEIVED[cls](error=e)
    except Exception as e:  # nothing raises out of a receiver
        return RECEIVED[cls](error=MessageError("malformed", repr(e)))


def is_undecodable(msg) -> bool:
    return getattr(msg, "error", None) is not None


def serial_of(msg):
    """The packet's serial number (None: a message not received through guard.py)."""
    return getattr(msg, "serial", None)


class GuardedSerializer(SerializerInterface):
    """SerializerInterface of a generated LCM type whose Deserialize never raises:
    a packet that fails decode_bytes is stored as the type's Undecodable message.
    `check(data) -> MessageError | None`, when given, is applied to the raw bytes
    first (the authentication); `sign(msg) -> bytes`, when given, encodes what a
    publisher sends (session.py's Session.Sign)."""

    def __init__(self, lcm_type, check=None, sign=None):
        SerializerInterface.__init__(self)
        self._lcm_type = lcm_type
        self._check = check
        self._sign = sign

    def __repr__(self):
        return f"GuardedSerializer({self._lcm_type.__name__})"

    def CreateDefaultValue(self):
        return AbstractValue.Make(self._lcm_type())

    def Deserialize(self, buffer, abstract_value):
        abstract_value.set_value(received(self._lcm_type, bytes(buffer), self._check))

    def Serialize(self, abstract_value):
        msg = abstract_value.get_value()
        return msg.encode() if self._sign is None else self._sign(msg)


__all__ = ["decode_bytes", "received", "GuardedSerializer", "ReceivedStatus",
           "ReceivedCommand", "is_undecodable", "serial_of"]
