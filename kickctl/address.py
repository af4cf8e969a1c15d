"""Network addresses: the one ``HOST:PORT`` parser, for the hardware bridge and for Ray clusters.

:func:`parse_host_port` reads ``HOST:PORT`` or ``SCHEME://HOST:PORT`` (IPv6 hosts in brackets:
``[::1]:PORT``) and raises :class:`AddressError` saying what is wrong, as a ``problem`` each
caller words in its own terms (the bridge's ``tcp://`` addresses in
:func:`kickctl.backends.hardware.protocol.parse_address`, Ray's ``ray://`` in
:func:`kickctl.executors.probe_ray_address`). This module imports nothing of kickctl.
"""

from __future__ import annotations

__all__ = ["PROBLEMS", "AddressError", "parse_host_port"]

#: What :class:`AddressError` can say, in the order they are checked.
PROBLEMS = ("scheme", "no_port", "no_host", "not_a_number", "out_of_range")


class AddressError(ValueError):
    """An address that is not ``[SCHEME://]HOST:PORT``.

    Attributes
    ----------
    text : str
        The address as given.
    problem : str
        One of :data:`PROBLEMS`: another scheme than the one expected, no port, no host, a port
        that is not a number, or one outside 1-65535.
    port : str
        The port as written (empty if there is none).
    number : int or None
        The port's number, if it is one.
    """

    def __init__(self, text: str, problem: str, port: str = "", number: int | None = None):
        super().__init__(f"address {text!r}: {problem.replace('_', ' ')}")
        self.text = text
        self.problem = problem
        self.port = port
        self.number = number


def parse_host_port(text: str, *, scheme: str, default_port: int | None = None) -> tuple[str, int]:
    """``(host, port)`` of ``HOST:PORT`` or ``SCHEME://HOST:PORT``.

    Parameters
    ----------
    text : str
        The address; surrounding white space is ignored. An IPv6 host is written in brackets
        (``[::1]:5``), its brackets are not part of the host returned.
    scheme : str
        The one scheme allowed (``"tcp"``, ``"ray"``); the address may also go without it.
    default_port : int, optional
        The port of an address given with its scheme and no port (``ray://HOST``); without it
        such an address has no port.

    Returns
    -------
    tuple of (str, int)
        The host and the port (1-65535).

    Raises
    ------
    AddressError
        Naming the first of :data:`PROBLEMS` the address has.
    """
    s = text.strip()
    prefix = f"{scheme}://"
    given = s.startswith(prefix)
    if given:
        s = s[len(prefix):]
    if "://" in s:
        raise AddressError(text, "scheme")
    if s.startswith("["):
        host, _, rest = s[1:].partition("]")
        port = rest.lstrip(":")
    else:
        host, sep, port = s.rpartition(":")
        if not sep:
            host, port = s, ""
    if not port and given and default_port is not None:
        port = str(default_port)
    if not port:
        raise AddressError(text, "no_port")
    if not host:
        raise AddressError(text, "no_host", port)
    try:
        number = int(port)
    except ValueError:
        raise AddressError(text, "not_a_number", port) from None
    if not 0 < number < 65536:
        raise AddressError(text, "out_of_range", port, number)
    return host, number
