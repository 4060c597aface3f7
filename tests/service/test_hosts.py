"""Hosts and origins over real HTTP: the DNS-rebinding request is refused, same origin means
scheme, host and port, and an explicit ``GRIDPLAN_ALLOWED_HOSTS`` list is honoured."""

from __future__ import annotations

import socket
from typing import Any

import httpx
import pytest

from service.settings import Settings
from tests.conftest import ServerProcess
from tests.support import assert_problem, read_answer

PLAN = {"map": {"preset": "paper-env1"}, "algorithm": "astar"}


def test_the_dns_rebinding_request_is_refused(server: ServerProcess, client: httpx.Client) -> None:
    evil = f"evil.example:{server.port}"
    r = client.post("/plan", json=PLAN, headers={"Host": evil, "Origin": f"http://{evil}"})
    body = assert_problem(r, 400, "host_not_allowed")
    assert "evil.example" in body["detail"]
    assert_problem(client.get("/jobs", headers={"Host": evil}), 400, "host_not_allowed")  # reads too
    assert_problem(client.get("/", headers={"Host": evil}), 400, "host_not_allowed")  # and the viewer
    assert client.get("/healthz", headers={"Host": evil}).status_code == 200  # probes answer any Host
    assert client.get("/readyz", headers={"Host": evil}).status_code == 200


@pytest.mark.parametrize(
    "host", ["127.0.0.1:{port}", "localhost:{port}", "LOCALHOST.", "[::1]:{port}", "10.1.2.3", "[fe80::1]:8000"]
)
def test_ip_addresses_and_localhost_are_always_accepted(server: ServerProcess, client: httpx.Client, host: str) -> None:
    r = client.get("/algorithms", headers={"Host": host.format(port=server.port)})
    assert r.status_code == 200, r.text


def test_a_request_without_host_is_not_refused(server: ServerProcess) -> None:
    with socket.create_connection(("127.0.0.1", server.port), timeout=10) as s:  # HTTP/1.0, no Host: no browser
        s.sendall(b"GET /algorithms HTTP/1.0\r\n\r\n")
        assert read_answer(s).startswith(b"HTTP/1.1 200 ")


def test_same_origin_is_scheme_host_and_port(server: ServerProcess, client: httpx.Client) -> None:
    port = server.port
    mine = f"localhost:{port}"
    for origin in (f"https://localhost:{port}", "https://localhost", f"http://localhost:{port + 1}", "http://localhost"):
        r = client.post("/maps", json={"grid": [[0, 1]]}, headers={"Host": mine, "Origin": origin})
        assert_problem(r, 403, "cross_origin_forbidden")
    r = client.post("/maps", json={"grid": [[0, 1]]}, headers={"Host": mine, "Origin": f"http://localhost:{port}"})
    assert r.status_code in (200, 201), r.text
    r = client.post("/maps", json={"grid": [[0, 1]]}, headers={"Host": "localhost", "Origin": "http://localhost:80"})
    assert r.status_code in (200, 201), r.text  # default ports are the same port


@pytest.fixture(scope="module")
def named(make_module_server: Any) -> ServerProcess:
    return make_module_server(  # type: ignore[no-any-return]
        GRIDPLAN_WORKERS="1", GRIDPLAN_ALLOWED_HOSTS="gridplan.example, *.robots.example"
    ).start()


def test_allowed_hosts_lists_names_and_subdomains(named: ServerProcess) -> None:
    with named.client() as c:
        for ok in ("gridplan.example", f"gridplan.example:{named.port}", "r1.robots.example", "a.b.robots.example:80"):
            assert c.get("/algorithms", headers={"Host": ok}).status_code == 200, ok
        for bad in ("robots.example", "gridplan.example.evil", "evil.example", "xrobots.example"):
            assert_problem(c.get("/algorithms", headers={"Host": bad}), 400, "host_not_allowed")
        assert c.get("/algorithms", headers={"Host": "127.0.0.1"}).status_code == 200  # addresses still are


def test_the_default_names_follow_the_bind_address() -> None:
    assert Settings(host="127.0.0.1").allowed_host_list == ["127.0.0.1"]
    assert Settings(host="gridplan.lan").allowed_host_list == ["gridplan.lan"]
    # every interface (Docker Compose binds 0.0.0.0): the machine's own name; the rest must be listed
    assert Settings(host="0.0.0.0").allowed_host_list == [socket.gethostname().lower()]
    assert Settings(host="0.0.0.0", allowed_hosts="a.example,*").allowed_host_list == ["a.example", "*"]
