"""The one HOST:PORT parser (kickctl.address) and the two users that word its errors: the hardware bridge's
``tcp://`` addresses and Ray's ``ray://`` cluster addresses."""

from __future__ import annotations

import pytest

from kickctl.address import PROBLEMS, AddressError, parse_host_port
from kickctl.backends.hardware.protocol import parse_address
from kickctl.executors import probe_ray_address


@pytest.mark.parametrize("text, scheme, host, port", [
    ("127.0.0.1:47300", "tcp", "127.0.0.1", 47300),
    ("tcp://127.0.0.1:47300", "tcp", "127.0.0.1", 47300),
    ("  tcp://cell.lab:1  ", "tcp", "cell.lab", 1),              # surrounding white space ignored
    ("tcp://[::1]:5", "tcp", "::1", 5),                           # IPv6 in brackets, brackets dropped
    ("[fe80::1%eth0]:65535", "tcp", "fe80::1%eth0", 65535),
    ("::1:8", "tcp", "::1", 8),                                   # unbracketed: the last colon splits
    ("ray://head:6379", "ray", "head", 6379),
    ("head:6379", "ray", "head", 6379),
])
def test_host_and_port(text, scheme, host, port):
    assert parse_host_port(text, scheme=scheme) == (host, port)


def test_the_default_port_is_for_an_address_given_with_its_scheme_only():
    assert parse_host_port("ray://head", scheme="ray", default_port=10001) == ("head", 10001)
    assert parse_host_port("ray://[::1]", scheme="ray", default_port=10001) == ("::1", 10001)
    assert parse_host_port("ray://head:7", scheme="ray", default_port=10001) == ("head", 7)
    with pytest.raises(AddressError) as e:
        parse_host_port("head", scheme="ray", default_port=10001)   # no scheme: no default
    assert e.value.problem == "no_port"


@pytest.mark.parametrize("text, problem, port", [
    ("udp://x:1", "scheme", ""),
    ("tcp://ray://x:1", "scheme", ""),           # a second scheme is no host
    ("tcp://host", "no_port", ""),
    ("host:", "no_port", ""),
    ("[::1]", "no_port", ""),
    (":5", "no_host", "5"),
    ("[]:5", "no_host", "5"),
    ("h:notaport", "not_a_number", "notaport"),
    ("h:0", "out_of_range", "0"),
    ("h:65536", "out_of_range", "65536"),
    ("h:-1", "out_of_range", "-1"),
])
def test_what_is_wrong_is_named(text, problem, port):
    with pytest.raises(AddressError) as e:
        parse_host_port(text, scheme="tcp")
    assert (e.value.problem, e.value.port, e.value.text) == (problem, port, text)
    assert e.value.problem in PROBLEMS and isinstance(e.value, ValueError)


# -- the bridge's wording ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("text, message", [
    ("udp://x:1", "bridge address 'udp://x:1': only tcp:// is supported"),
    ("tcp://host", "bridge address 'tcp://host': expected tcp://HOST:PORT"),
    ("tcp://:5", "bridge address 'tcp://:5': expected tcp://HOST:PORT"),
    ("tcp://h:notaport", "bridge address 'tcp://h:notaport': port 'notaport' is not a number"),
    ("tcp://h:70000", "bridge address 'tcp://h:70000': port 70000 out of range"),
])
def test_bridge_addresses_are_worded_as_the_bridge(text, message):
    with pytest.raises(ValueError) as e:
        parse_address(text)
    assert str(e.value) == message


def test_a_bridge_address_prints_as_tcp():
    a = parse_address("[::1]:47300")
    assert (a.host, a.port, str(a)) == ("::1", 47300, "tcp://::1:47300")


# -- Ray's wording ----------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("text, message", [
    ("http://h:1", "Ray address 'http://h:1': expected HOST:PORT or ray://HOST[:PORT]"),
    ("nohostport", "Ray address 'nohostport': expected HOST:PORT (a port number)"),
    ("127.0.0.1:x", "Ray address '127.0.0.1:x': expected HOST:PORT (a port number)"),
    (":5", "Ray address ':5': expected HOST:PORT"),
    ("h:0", "Ray address 'h:0': expected HOST:PORT"),
    ("ray://h:65536", "Ray address 'ray://h:65536': expected HOST:PORT"),
])
def test_ray_addresses_are_worded_as_ray(text, message):
    with pytest.raises(ValueError) as e:
        probe_ray_address(text)
    assert str(e.value) == message


def test_a_ray_client_address_without_a_port_is_probed_at_10001(monkeypatch):
    import socket

    tried = []

    def refuse(where, timeout):
        tried.append(where)
        raise ConnectionRefusedError(111, "Connection refused")

    monkeypatch.setattr(socket, "create_connection", refuse)
    with pytest.raises(ValueError, match=r"^no Ray cluster at ray://\[::1\]: cannot connect to ::1:10001 "):
        probe_ray_address("ray://[::1]")
    assert tried == [("::1", 10001)]
