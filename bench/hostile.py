"""Hostile clients against ``gridplan serve`` with its default guards: trickling connections,
random API keys, a DNS-rebinding request, and schemathesis with every check.

* **Trickle** (the issue's probe, at 10,000 connections): a load generator in a process of
  its own (``python -m bench.hostile trickle``, its own file descriptors: it raises its soft
  ``RLIMIT_NOFILE`` to the hard limit, 20,000 here) keeps trying to hold N connections, half
  trickling a request line and headers, half trickling the body of a ``POST /plan`` sent
  with a valid key of their own (the worst case: an unauthenticated body is refused from
  its headers). Every connection sends one byte every 5 s and, when the server closes it,
  comes back at its next tick, as slowloris does. Meanwhile this process probes
  ``/healthz`` on a new connection every 50 ms and plans A* on ``paper-env1`` with another
  key on a keep-alive connection, the same way as in the idle run before; the server's
  RSS and open descriptors are sampled every second, and its RSS again after the attack.
* **Random keys**: ``GET /jobs`` by a valid key every 50 ms while 100 requests a second with
  random keys (half of the checksummed shape, half of the old one) come from 250 loopback
  addresses (each under the failed-auth budget: the key check itself is what is measured)
  and from one address (past its budget: 429s). The baseline runs the same generator at
  the same rate against a canned-401 listener of its own, so that the generator's CPU on
  the shared cores is in both figures; the figure with no generator at all is shown too.
* **Rebinding**: the probe's request, ``Host: evil.example:PORT`` with a matching Origin.
* **schemathesis**: ``schemathesis run --checks all`` over every phase, as the test suite
  runs it (``tests/service/schemathesis.toml``), against a server with its short limits.

The figures are medians and p99s over the run; every "idle" figure is measured in the same
server minutes before the loaded one. The machine is 2 cores shared with other work: the
load generator takes one of them during the trickle, which the server and the probes share.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import re
import resource
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import tomllib
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from .record import Config, Recorder, SectionSpec, TargetSpec
from .service import ROOT, Server, _uptime
from .stats import fmt_s

__all__ = ["SECTIONS", "run_hostile"]

PLAN = {"map": {"preset": "paper-env1"}, "algorithm": "astar"}
TRICKLE_EVERY_S = 5.0
HEALTHZ_EVERY_S = 0.05
GB = 1024**3
MB = 1024**2
SCHEMATHESIS_CONFIG = ROOT / "tests" / "service" / "schemathesis.toml"
SCHEMATHESIS_SERVER = ROOT / "tests" / "service" / "schemathesis-server.toml"
"""The test suite's schemathesis settings and its server's short limits (data files, read as they are)."""


# ---- the load generators (run as ``python -m bench.hostile …`` in a process of their own) ----------


def _raise_fd_limit() -> int:
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft != hard:
        resource.setrlimit(resource.RLIMIT_NOFILE, (hard, hard))
    return resource.getrlimit(resource.RLIMIT_NOFILE)[0]


class _Trickler(asyncio.Protocol):
    """One connection: what the server sends is only counted."""

    def __init__(self, stats: dict[str, Any]) -> None:
        self.stats = stats
        self.transport: asyncio.Transport | None = None
        self.answered = False

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]
        self.stats["open"] += 1
        self.stats["max_open"] = max(self.stats["max_open"], self.stats["open"])

    def data_received(self, data: bytes) -> None:
        if not self.answered and data.startswith(b"HTTP/1.1 "):
            self.answered = True
            key = data[9:12].decode("latin-1")
            self.stats["answers"][key] = self.stats["answers"].get(key, 0) + 1

    def connection_lost(self, exc: Exception | None) -> None:
        self.stats["open"] -= 1
        self.stats["closed"] += 1
        self.transport = None


async def _trickle(port: int, n: int, key: str, duration_s: float, sources: list[str]) -> dict[str, Any]:
    loop = asyncio.get_running_loop()
    stats: dict[str, Any] = {"open": 0, "max_open": 0, "connects": 0, "connect_errors": 0, "closed": 0, "answers": {}}
    header_head = b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Trickle: "
    auth = b"Authorization: Bearer " + key.encode() + b"\r\n" if key else b""
    body_head = (
        b"POST /plan HTTP/1.1\r\nHost: 127.0.0.1\r\n" + auth
        + b"Content-Type: application/json\r\nContent-Length: 100000\r\n\r\n{"
    )  # fmt: skip
    stop = loop.time() + duration_s

    async def slot(i: int) -> None:
        head = header_head if i % 2 == 0 else body_head
        await asyncio.sleep(random.uniform(0, TRICKLE_EVERY_S))  # spread the ticks
        proto: _Trickler | None = None
        while loop.time() < stop:
            if proto is None or proto.transport is None:
                try:
                    stats["connects"] += 1
                    _, proto = await loop.create_connection(
                        lambda: _Trickler(stats), "127.0.0.1", port, local_addr=(sources[i % len(sources)], 0)
                    )
                    assert proto.transport is not None
                    proto.transport.write(head)
                except OSError:
                    stats["connect_errors"] += 1
                    proto = None
            elif not proto.transport.is_closing():
                proto.transport.write(b"a")
            await asyncio.sleep(TRICKLE_EVERY_S)
        if proto is not None and proto.transport is not None:
            proto.transport.abort()

    await asyncio.gather(*(slot(i) for i in range(n)))
    await asyncio.sleep(0.5)
    return stats


_CANNED_401 = (
    b"HTTP/1.1 401 Unauthorized\r\ncontent-type: application/problem+json\r\ncontent-length: 120\r\n"
    b'www-authenticate: Bearer realm="gridplan"\r\n\r\n' + b" " * 120
)


class _Sink(asyncio.Protocol):
    """Answers every request with a canned 401: the random-key load aimed at no server, so the
    idle baseline carries the load generator's own CPU as the loaded run does."""

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]
        self.buf = b""

    def data_received(self, data: bytes) -> None:
        self.buf += data
        while b"\r\n\r\n" in self.buf:
            _, _, self.buf = self.buf.partition(b"\r\n\r\n")
            self.transport.write(_CANNED_401)  # type: ignore[attr-defined]


async def _random_keys(port: int, rate: float, duration_s: float, sources: list[str], sink: bool) -> dict[str, Any]:
    """``GET /jobs`` with random keys at ``rate`` a second, round robin over keep-alive
    connections from ``sources`` (at least 20 connections, each used by one request at a
    time); statuses counted. With ``sink``, aimed at a canned-401 listener in this process."""
    stats: dict[str, Any] = {"sent": 0, "errors": 0, "statuses": {}}
    if sink:
        server = await asyncio.get_running_loop().create_server(_Sink, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
    per = max(1, -(-20 // len(sources)))
    slots = [(src, k) for src in sources for k in range(per)]
    conns: dict[tuple[str, int], tuple[asyncio.StreamReader, asyncio.StreamWriter]] = {}
    locks = {slot: asyncio.Lock() for slot in slots}

    async def one(slot: tuple[str, int], key: str) -> None:
        async with locks[slot]:
            try:
                if slot not in conns:
                    conns[slot] = await asyncio.open_connection("127.0.0.1", port, local_addr=(slot[0], 0))
                reader, writer = conns[slot]
                writer.write(f"GET /jobs HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {key}\r\n\r\n".encode())
                head = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), 10)
                length = next(int(ln.split(b":")[1]) for ln in head.split(b"\r\n") if ln.lower().startswith(b"content-length"))
                await reader.readexactly(length)
                code = head[9:12].decode()
                stats["statuses"][code] = stats["statuses"].get(code, 0) + 1
            except (OSError, asyncio.IncompleteReadError, TimeoutError, StopIteration):
                stats["errors"] += 1
                conns.pop(slot, None)

    loop = asyncio.get_running_loop()
    t0 = loop.time()
    tasks = []
    while (now := loop.time()) - t0 < duration_s:
        i = stats["sent"]
        key = "gpk_" + "".join(secrets.choice("0123456789abcdefABCDEF") for _ in range(46)) if i % 2 else (
            "gp_" + secrets.token_urlsafe(32)
        )  # fmt: skip
        tasks.append(asyncio.ensure_future(one(slots[i % len(slots)], key)))
        stats["sent"] += 1
        await asyncio.sleep(max(0.0, t0 + stats["sent"] / rate - now))
    await asyncio.gather(*tasks)
    for _, writer in conns.values():
        writer.close()
    return stats


def _sources(count: int, third_octet: int) -> list[str]:
    return [f"127.0.{third_octet}.{i}" for i in range(1, count + 1)]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m bench.hostile", description="Load generators of the hostile section.")
    sub = ap.add_subparsers(dest="mode", required=True)
    t = sub.add_parser("trickle")
    t.add_argument("--port", type=int, required=True)
    t.add_argument("--n", type=int, default=10_000)
    t.add_argument("--key", default="", help="the bodies' API key (none: refused from their headers)")
    t.add_argument("--duration", type=float, required=True)
    r = sub.add_parser("randomkeys")
    r.add_argument("--port", type=int, required=True)
    r.add_argument("--rate", type=float, default=100.0)
    r.add_argument("--addresses", type=int, default=250)
    r.add_argument("--duration", type=float, required=True)
    r.add_argument("--sink", action="store_true", help="aim at a canned-401 listener of our own (the baseline)")
    args = ap.parse_args(argv)
    try:
        import uvloop

        uvloop.install()
    except ImportError:
        pass
    if args.mode == "trickle":
        limit = _raise_fd_limit()
        out = asyncio.run(_trickle(args.port, args.n, args.key, args.duration, _sources(20, 2)))
        out["fd_limit"] = limit
    else:
        out = asyncio.run(_random_keys(args.port, args.rate, args.duration, _sources(args.addresses, 1), args.sink))
    print(json.dumps(out))


# ---- the section ---------------------------------------------------------------------------------------


def _rss(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def _fds(pid: int) -> int | None:
    try:
        return len(os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return None


def _healthz_once(port: int) -> float | None:
    """Seconds for ``GET /healthz`` on a new connection (connect included); None on a failure."""
    t0 = time.perf_counter()
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
            s.sendall(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
            data = b""
            while chunk := s.recv(4096):
                data += chunk
    except OSError:
        return None
    return time.perf_counter() - t0 if data.startswith(b"HTTP/1.1 200 ") else None


class _Probes:
    """``/healthz`` every 50 ms (new connections) and a keyed client's requests back to back,
    in threads, for ``seconds``; latencies and failures kept."""

    def __init__(self, srv: Server, key: str, what: str) -> None:
        self.srv, self.key, self.what = srv, key, what
        self.healthz: list[float] = []
        self.healthz_failed = 0
        self.keyed: list[float] = []
        self.keyed_failed: dict[str, int] = {}

    def run(self, seconds: float, keyed_every_s: float = 0.0) -> _Probes:
        stop = time.monotonic() + seconds

        def healthz() -> None:
            while time.monotonic() < stop:
                t = _healthz_once(self.srv.port)
                if t is None:
                    self.healthz_failed += 1
                else:
                    self.healthz.append(t)
                time.sleep(HEALTHZ_EVERY_S)

        def keyed() -> None:
            headers = {"Authorization": f"Bearer {self.key}"}
            seed = 0
            with httpx.Client(base_url=self.srv.base, timeout=60, headers=headers) as c:
                while time.monotonic() < stop:
                    seed += 1
                    t0 = time.perf_counter()
                    try:
                        if self.what == "plan":
                            r = c.post("/plan", params={"wait": 30}, json={**PLAN, "seed": seed})
                        else:
                            r = c.get("/jobs", params={"limit": 1})
                        took = time.perf_counter() - t0
                        if r.status_code == 200:
                            self.keyed.append(took)
                        else:
                            self.keyed_failed[str(r.status_code)] = self.keyed_failed.get(str(r.status_code), 0) + 1
                    except httpx.HTTPError as exc:
                        name = type(exc).__name__
                        self.keyed_failed[name] = self.keyed_failed.get(name, 0) + 1
                    time.sleep(keyed_every_s)

        threads = [threading.Thread(target=healthz), threading.Thread(target=keyed)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        return self


def _q(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def _failures(p: _Probes) -> str:
    parts = [f"healthz {p.healthz_failed}"] + [f"{k} {v}" for k, v in sorted(p.keyed_failed.items())]
    return ", ".join(parts)


def _keys(srv: Server, names: tuple[str, ...]) -> dict[str, str]:
    from service.storage import migrate

    srv.db_path.parent.mkdir(parents=True, exist_ok=True)
    migrate.upgrade(f"sqlite:///{srv.db_path}")
    env = {**os.environ, "GRIDPLAN_DATABASE_URL": f"sqlite:///{srv.db_path}"}
    out = {}
    for name in names:
        done = subprocess.run([sys.executable, "-m", "service", "keys", "create", name], cwd=ROOT, env=env,
                              capture_output=True, text=True, check=True)  # fmt: skip
        out[name] = done.stdout.strip()
    return out


def _generator(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "bench.hostile", *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip


def _finish(gen: subprocess.Popen[str], timeout: float) -> dict[str, Any]:
    try:
        out, err = gen.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        gen.kill()
        out, err = gen.communicate()
    try:
        return json.loads(out.strip().splitlines()[-1])  # type: ignore[no-any-return]
    except (ValueError, IndexError):
        return {"error": (err or out)[-500:]}


def _trickle_run(cfg: Config, rec: Recorder, tmp: Path) -> None:
    n = 2000 if cfg.quick else 10_000
    idle_s, ramp_s, attack_s = (10.0, 10.0, 20.0) if cfg.quick else (20.0, 20.0, 60.0)
    srv = Server(tmp, {}, name="trickle")
    keys = _keys(srv, ("victim", "bulk"))
    srv.start()
    try:
        assert srv.proc is not None
        pid = srv.proc.pid
        _Probes(srv, keys["victim"], "plan").run(3.0)  # warm-up
        idle = _Probes(srv, keys["victim"], "plan").run(idle_s)
        rss_base = _rss(pid) or 0
        fds_base = _fds(pid) or 0
        gen = _generator("trickle", "--port", str(srv.port), "--n", str(n), "--key", keys["bulk"],
                         "--duration", str(ramp_s + attack_s + 2))  # fmt: skip
        time.sleep(ramp_s)
        samples: list[tuple[int, int]] = []
        sampling = True

        def sample() -> None:
            while sampling:
                samples.append((_rss(pid) or 0, _fds(pid) or 0))
                time.sleep(1.0)

        sampler = threading.Thread(target=sample)
        sampler.start()
        loaded = _Probes(srv, keys["victim"], "plan").run(attack_s)
        sampling = False
        sampler.join()
        stats = _finish(gen, 60)
        time.sleep(10.0)  # the server sees the closes; nothing is left to time out
        rss_after = _rss(pid) or 0
        fds_after = _fds(pid) or 0
    finally:
        srv.stop()
    peak_rss = max((r for r, _ in samples), default=0)
    peak_fds = max((f for _, f in samples), default=0)
    t = rec.table(
        f"{n:,} connections trickling a byte every {TRICKLE_EVERY_S:g} s (half headers, half bodies with a valid key)",
        ["What", "Idle", f"Under the trickle ({attack_s:g} s)", "Target"],
    )
    t.add("/healthz (new connection) median", fmt_s(_q(idle.healthz, 50)), fmt_s(_q(loaded.healthz, 50)), "")
    t.add("/healthz p99", fmt_s(_q(idle.healthz, 99)), fmt_s(_q(loaded.healthz, 99)), "≤ 100 ms")
    t.add("another key's A* plan median", fmt_s(_q(idle.keyed, 50)), fmt_s(_q(loaded.keyed, 50)), "")
    t.add("another key's A* plan p99", fmt_s(_q(idle.keyed, 99)), fmt_s(_q(loaded.keyed, 99)), "≤ 2× idle p99")
    t.add("probes (healthz / plans)", f"{len(idle.healthz)} / {len(idle.keyed)}", f"{len(loaded.healthz)} / {len(loaded.keyed)}", "")
    t.add("failed probes", _failures(idle), _failures(loaded), "")
    t.add("server RSS", f"{rss_base / MB:.0f} MB", f"peak {peak_rss / MB:.0f} MB; {rss_after / MB:.0f} MB 10 s after",
          "≤ 1.5 GB; after ≤ idle + 200 MB")  # fmt: skip
    t.add("server open descriptors", str(fds_base), f"peak {peak_fds}; {fds_after} after", "")
    if "error" in stats:
        t.note(f"load generator: {stats['error']}")
    else:
        t.note(
            f"Load generator: {stats['connects']:,} connects ({stats['connect_errors']:,} refused or failed), "
            f"{stats['closed']:,} closed by the server, at most {stats['max_open']:,} open at once from its side "
            f"(soft RLIMIT_NOFILE raised to {stats['fd_limit']:,}); first answers it got: {stats['answers']}."
        )
    hp99, pp99, ip99 = _q(loaded.healthz, 99), _q(loaded.keyed, 99), _q(idle.keyed, 99)
    partial = "quick run: 2,000 connections" if cfg.quick else None
    rec.target("trickle_healthz", f"/healthz p99 {fmt_s(hp99)} (idle {fmt_s(_q(idle.healthz, 99))})",
               None if hp99 is None else hp99 <= 0.1 and loaded.healthz_failed == 0, partial)  # fmt: skip
    rec.target("trickle_plan", f"plan p99 {fmt_s(pp99)} against idle {fmt_s(ip99)}",
               None if pp99 is None or ip99 is None else pp99 <= 2 * ip99 and not loaded.keyed_failed, partial)  # fmt: skip
    rec.target("trickle_rss", f"peak {peak_rss / MB:.0f} MB, {rss_after / MB:.0f} MB after (idle {rss_base / MB:.0f} MB)",
               peak_rss <= 1.5 * GB and rss_after <= rss_base + 200 * MB, partial)  # fmt: skip


def _random_keys_run(cfg: Config, rec: Recorder, tmp: Path) -> None:
    run_s = 10.0 if cfg.quick else 30.0
    srv = Server(tmp, {}, name="randomkeys")
    keys = _keys(srv, ("victim",))
    srv.start()
    runs: dict[str, tuple[_Probes, dict[str, Any]]] = {}
    try:
        _Probes(srv, keys["victim"], "jobs").run(3.0, 0.05)
        runs["nobody"] = (_Probes(srv, keys["victim"], "jobs").run(run_s, 0.05), {})
        for label, extra in (
            ("250 addresses, aimed at a sink (the baseline)", ("--addresses", "250", "--sink")),
            ("250 addresses", ("--addresses", "250")),
            ("one address", ("--addresses", "1")),
        ):
            gen = _generator("randomkeys", "--port", str(srv.port), "--rate", "100", "--duration", str(run_s + 1), *extra)
            time.sleep(1.0)
            probes = _Probes(srv, keys["victim"], "jobs").run(run_s, 0.05)
            runs[label] = (probes, _finish(gen, 60))
    finally:
        srv.stop()
    base_label = "250 addresses, aimed at a sink (the baseline)"
    base_p50 = _q(runs[base_label][0].keyed, 50)
    idle_p50 = _q(runs["nobody"][0].keyed, 50)
    t = rec.table("A valid key's GET /jobs (every 50 ms) while 100 requests a second carry random keys",
                  ["Random keys from", "GET /jobs median", "p99", "vs baseline", "vs no load at all", "Random-key answers",
                   "Target"])  # fmt: skip
    verdicts = []
    for label, (probes, stats) in runs.items():
        p50 = _q(probes.keyed, 50)
        ratio = None if p50 is None or base_p50 is None else p50 / base_p50
        raw = None if p50 is None or idle_p50 is None else p50 / idle_p50
        answers = "" if not stats else (stats.get("error") or f"{stats['sent']} sent: {stats['statuses']}, {stats['errors']} errors")
        loaded = label in ("250 addresses", "one address")
        t.add(label, fmt_s(p50), fmt_s(_q(probes.keyed, 99)), "" if ratio is None else f"{ratio:.2f}×",
              "" if raw is None else f"{raw:.2f}×", answers, "≤ 1.5×" if loaded else "")  # fmt: skip
        if loaded:
            verdicts.append((label, ratio, raw))
    t.note("Half the random keys have the checksummed shape (refused without hashing), half the old shape "
           "(hashed, then missed in the in-memory set); neither reads the database. The load generator shares "
           "the 2 cores: the baseline runs it at the same rate against a canned-401 listener of its own, so the "
           "ratio is what the random keys cost the server; the ratio to no load at all includes the generator.")  # fmt: skip
    listed = "; ".join(f"{label} {r:.2f}× ({raw:.2f}× no load)" if r is not None and raw is not None else f"{label} —"
                       for label, r, raw in verdicts)  # fmt: skip
    rec.target("random_keys", f"p50 {fmt_s(base_p50)} baseline: {listed}",
               all(r is not None and r <= 1.5 for _, r, _ in verdicts) if verdicts else None)  # fmt: skip


def _rebinding_run(rec: Recorder, tmp: Path) -> None:
    srv = Server(tmp, {"GRIDPLAN_WORKERS": "1"}, name="rebinding")
    srv.start()
    try:
        evil = f"evil.example:{srv.port}"
        with httpx.Client(base_url=srv.base, timeout=30) as c:
            r = c.post("/plan", json=PLAN, headers={"Host": evil, "Origin": f"http://{evil}"})
            tls = c.post("/plan", json=PLAN, headers={"Origin": f"https://127.0.0.1:{srv.port}"})
    finally:
        srv.stop()
    code = r.json().get("code") if r.headers.get("content-type", "").startswith("application/problem") else None
    tls_code = tls.json().get("code") if tls.status_code >= 400 else None
    t = rec.table("DNS rebinding and origins (the probe's requests)", ["Request", "Answer"])
    t.add(f"POST /plan, Host: {evil}, Origin: http://{evil}", f"{r.status_code} {code}")
    t.add(f"POST /plan, Origin: https://127.0.0.1:{srv.port} to the plain-http server", f"{tls.status_code} {tls_code}")
    rec.target("rebinding", f"{r.status_code} {code}; https Origin: {tls.status_code} {tls_code}",
               r.status_code in (400, 403) and bool(code) and tls.status_code == 403)  # fmt: skip


def _schemathesis_run(rec: Recorder, tmp: Path) -> None:
    exe = shutil.which("schemathesis", path=str(Path(sys.executable).parent)) or shutil.which("schemathesis")
    if exe is None:
        rec.target("schemathesis", "schemathesis (the dev extra) is not installed", None)
        return
    srv = Server(tmp, tomllib.loads(SCHEMATHESIS_SERVER.read_text())["env"], name="schemathesis")
    key = _keys(srv, ("schemathesis",))["schemathesis"]
    srv.start()
    cmd = [exe, "--config-file", str(SCHEMATHESIS_CONFIG), "--no-color", "run", f"{srv.base}/openapi.json", "--checks", "all",
           "--phases", "examples,coverage,fuzzing,stateful", "--header", f"Authorization: Bearer {key}",
           "--max-examples", "20", "--seed", "1", "--workers", "1", "--suppress-health-check", "all",
           "--generation-database", "none"]  # fmt: skip
    t0 = time.perf_counter()
    try:
        done = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, timeout=300, check=False)
    finally:
        srv.stop()
    took = time.perf_counter() - t0
    out = done.stdout + done.stderr
    summary = out[out.rfind("SUMMARY"):] if "SUMMARY" in out else out[-1500:]
    cases = next((ln.strip() for ln in summary.splitlines() if re.match(r"\s*\d+ generated", ln)), "—")
    t = rec.table("schemathesis run --checks all (examples, coverage, fuzzing, stateful; 20 cases an operation, seed 1)",
                  ["Exit code", "Test cases", "Wall time"])  # fmt: skip
    t.add(str(done.returncode), cases, fmt_s(took))
    rec.target("schemathesis", f"exit {done.returncode}: {cases}", done.returncode == 0)


def _bodies_run(rec: Recorder, tmp: Path) -> None:
    """The gzip bomb and the legal 4096² body of ``bench/hostile_bodies.py``, on one keyed server."""
    from . import hostile_bodies as hb

    fig = hb.run_bodies(tmp)
    ok = hb.verdicts(fig)
    idle = fig["idle"]
    t = rec.table(
        "Bodies: a gzip bomb (256 MB inflated) and a legal 4096² map as gzip JSON, /healthz probed every 10 ms",
        ["Request", "Answer", "After", "/healthz p99", "Another key's plan p99", "RSS peak"],
    )
    t.add("idle (pooled windows)", "", "", fmt_s(idle["healthz_p99_s"]), fmt_s(idle["plan_p99_s"]), "")
    for name, label in (("bomb_key", "bomb to POST /maps, with a key"), ("bomb_nokey", "bomb, no key")):
        b = fig[name]
        t.add(label, f"{b['status']} {b['code']}", fmt_s(b["answer_s"]), fmt_s(b["healthz_p99_s"]),
              fmt_s(b["plan_p99_s"]), f"{b['rss_peak_mb']:.0f} MB")  # fmt: skip
    for name, label in (("legal_maps", "4096² to POST /maps"), ("legal_plan", "4096² inline in POST /plan?wait=0")):
        f = fig[name]
        t.add(label, f"{f['status']} {f['code']}", fmt_s(f["answer_s"]), fmt_s(f["healthz_p99_s"]), "",
              f"{f['rss_peak_mb']:.0f} MB")  # fmt: skip
    t.note(f"RSS: {fig['rss_baseline_mb']:.0f} MB at the start, {fig['rss_final_mb']:.0f} MB at the end.")
    bomb = fig["bomb_key"]
    rec.target("bodies_bomb", f"{bomb['status']} {bomb['code']} after {fmt_s(bomb['answer_s'])}, /healthz p99 "
               f"{fmt_s(bomb['healthz_p99_s'])}, RSS peak {bomb['rss_peak_mb']:.0f} MB",
               all(v for k, v in ok.items() if k.startswith("bomb_")))  # fmt: skip
    legal = [fig[n] for n in ("legal_maps", "legal_plan")]
    rec.target("bodies_legal", "; ".join(f"{f['status']} after {fmt_s(f['answer_s'])}" for f in legal),
               all(v for k, v in ok.items() if k.startswith("legal_")) and ok["no_probe_failed"])  # fmt: skip


def run_hostile(cfg: Config, rec: Recorder) -> None:
    rec.text(f"Load at start: `{_uptime()}` (2 cores shared with other work: figures are from a loaded machine).")
    with tempfile.TemporaryDirectory(prefix="gridplan-bench-hostile-") as d:
        tmp = Path(d)
        _rebinding_run(rec, tmp)
        _random_keys_run(cfg, rec, tmp)
        _trickle_run(cfg, rec, tmp)
        _schemathesis_run(rec, tmp)
        _bodies_run(rec, tmp)
    rec.text(f"Load at end: `{_uptime()}`.")


SECTIONS = [
    SectionSpec(
        "hostile",
        "12. Hostile clients: trickles, random keys, rebinding, the OpenAPI document, hostile bodies (request guards)",
        run_hostile,
        (600, 320),
        (
            TargetSpec("trickle_healthz", "10,000 trickling connections: /healthz p99 ≤ 100 ms"),
            TargetSpec("trickle_plan", "10,000 trickling connections: another key's plan p99 ≤ 2× idle"),
            TargetSpec("trickle_rss", "10,000 trickling connections: server RSS ≤ 1.5 GB, back within 200 MB after"),
            TargetSpec("random_keys", "100 random-key requests/s: a valid key's GET /jobs p50 ≤ 1.5× idle"),
            TargetSpec("rebinding", "The DNS-rebinding request is refused (400 or 403 with a code)"),
            TargetSpec("schemathesis", "schemathesis with all checks: 0 failures"),
            TargetSpec("bodies_bomb", "A 256 MB gzip bomb: 413, /healthz p99 ≤ 100 ms, RSS peak ≤ 1.5 GB and back"),
            TargetSpec("bodies_legal", "A legal 4096² gzip JSON map accepted within 3 s, /healthz p99 ≤ 100 ms"),
        ),
    )
]


if __name__ == "__main__":
    main()
