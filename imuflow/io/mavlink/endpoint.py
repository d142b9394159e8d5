"""MAVLink link strings: ``udpin:HOST:PORT``, ``udpout:HOST:PORT``, ``tcp:HOST:PORT``,
``tcpin:HOST:PORT`` or a serial device path, parsed into an :class:`Endpoint`.

The schemes are pymavlink ``mavutil.mavlink_connection``'s (and MAVProxy's ``--master`` /
``--out``): ``udpin`` listens, ``udpout`` sends to a listener, ``tcp`` connects, ``tcpin``
listens for one client. Used by the live link (:class:`~imuflow.io.mavlink.link.MavlinkLink`)
and the vehicle emulator (:mod:`imuflow.io.emulator`).
"""

from __future__ import annotations

from dataclasses import dataclass

from imuflow.errors import UserInputError

ACCEPTED_DEVICES = ("udpin:HOST:PORT (listen), udpout:HOST:PORT (send to), tcp:HOST:PORT "
                    "(connect), tcpin:HOST:PORT (listen), or a serial device path with a baud rate")

NETWORK_SCHEMES = ("udpin", "udpout", "tcp", "tcpin")


class LinkError(UserInputError, OSError):
    """A MAVLink link that cannot be opened; the message says what was tried and what is accepted.

    A :class:`~imuflow.errors.UserInputError`: a node shows the message, without a traceback.
    """


@dataclass(frozen=True)
class Endpoint:
    """A parsed MAVLink link string.

    Attributes
    ----------
    scheme : ``"udpin"``, ``"udpout"``, ``"tcp"``, ``"tcpin"`` or ``"serial"``
    host, port : the network address (network schemes; ``""`` and 0 for serial)
    path : the serial device (``"serial"``; the part before a ``,`` as in ``/dev/ttyACM0,115200``)
    """

    scheme: str
    host: str = ""
    port: int = 0
    path: str = ""


def host_port(text: str, default_host: str | None = None) -> tuple[str, int] | None:
    """``(host, port)`` of ``HOST:PORT``, or of ``PORT`` alone when ``default_host`` is given.

    The port is the part after the last ``:`` and must be an integer in 0..65535; returns None
    for anything else.
    """
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = default_host, text
    if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        return None
    return host, int(port)


def parse_endpoint(spec: str) -> Endpoint:
    """Parse a link string (module docstring).

    Raises
    ------
    LinkError : a network scheme with a malformed ``HOST:PORT``, or a scheme that is not
        accepted (``udp:``, ``mcast:``, ``ws:``, ...); the message lists what is accepted
    """
    scheme, sep, rest = spec.partition(":")
    if sep and scheme in NETWORK_SCHEMES:
        hp = host_port(rest)
        if hp is None:
            raise LinkError(f"bad MAVLink link {spec!r}: expected {scheme}:HOST:PORT; accepted: "
                            f"{ACCEPTED_DEVICES}")
        return Endpoint(scheme, *hp)
    if ":" in spec and not spec.startswith("/"):
        raise LinkError(f"unsupported MAVLink link {spec!r}; accepted: {ACCEPTED_DEVICES}")
    return Endpoint("serial", path=spec.split(",")[0])
