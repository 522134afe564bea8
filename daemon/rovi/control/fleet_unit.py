"""The unit's network for the fleet: a rovi.service drop-in that opens exactly the broker (docs/fleet.md).

The unit runs with ``PrivateNetwork=yes``, ``IPAddressDeny=any`` and only ``AF_UNIX``. The fleet needs one TCP
peer, so the drop-in gives the host's network back (``PrivateNetwork=no``), adds only the address families of
the broker's addresses and allows IP traffic to and from those addresses alone. ``IPAddressAllow=`` takes
addresses, not names: a broker given by name is resolved now (rerun after its address changes), and the
nameservers of /etc/resolv.conf are allowed too, since the daemon resolves the name again at run time. With the
fleet off the drop-in opens nothing.
"""

from __future__ import annotations

import ipaddress
import socket
from pathlib import Path

from rovi.config.schema import parse_broker
from rovi.errors import RoviError

RESOLV_CONF = Path("/etc/resolv.conf")
HEADER = "# rovi.service drop-in written by `rovi check -c {source} --unit-dropin` (make install does it).\n"


def unit_dropin(config, resolv_conf: Path = RESOLV_CONF) -> str:
    head = HEADER.format(source=config.source)
    fleet = config.fleet
    if not fleet.enabled:
        return head + ("# fleet.enabled is false: nothing is opened "
                       "(the unit keeps PrivateNetwork=yes, IPAddressDeny=any).\n")
    broker = parse_broker(fleet.broker)
    literal = _literal(broker.host)
    addresses = [literal] if literal else _resolve(broker.host, broker.port)
    nameservers = [] if literal else _nameservers(resolv_conf)
    allowed = sorted(set(addresses + nameservers), key=lambda a: (a.version, a))
    families = " ".join(name for version, name in ((4, "AF_INET"), (6, "AF_INET6"))
                        if any(a.version == version for a in allowed))
    text = head + f"# It opens the network to the fleet's broker {broker} only.\n"
    if not literal:
        text += (f"# {broker.host} resolved to {', '.join(map(str, addresses))} when this was written; "
                 "run it again if that changes.\n")
        if nameservers:
            text += f"# The nameservers of {resolv_conf} are allowed too: the daemon resolves the name at run time.\n"
        else:
            text += f"# {resolv_conf} names no nameserver: the name must resolve from /etc/hosts at run time.\n"
    text += "[Service]\nPrivateNetwork=no\n"
    text += f"RestrictAddressFamilies=AF_UNIX {families}\n"
    text += "".join(f"IPAddressAllow={a}\n" for a in allowed)
    return text


def _literal(host: str):
    try:
        return ipaddress.ip_address(host)
    except ValueError:
        return None


def _resolve(host: str, port: int) -> list:
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except OSError as exc:
        raise RoviError(f"fleet.broker: cannot resolve {host!r} for IPAddressAllow= ({exc}); give the broker's "
                        "address instead") from None
    return sorted({ipaddress.ip_address(info[4][0].split("%")[0]) for info in infos}, key=lambda a: (a.version, a))


def _nameservers(resolv_conf: Path) -> list:
    try:
        lines = resolv_conf.read_text().splitlines()
    except OSError:
        return []
    found = []
    for line in lines:
        parts = line.split()
        if len(parts) >= 2 and parts[0] == "nameserver":
            address = _literal(parts[1].split("%")[0])
            if address is not None:
                found.append(address)
    return found
