"""serve's API processes: each listens on its own SO_REUSEPORT socket with TCP_NODELAY on every
connection, and serve refuses a port that something else already listens on."""

from __future__ import annotations

import asyncio
import os
import socket
import subprocess
import sys

import pytest

from service.api_process import inherited_socket, listening_socket

from .service_helpers import free_port

pytestmark = [pytest.mark.processes]


def test_connections_have_tcp_nodelay_and_the_port_is_shared_by_reuseport():
    port = free_port()
    # As serve binds them and an API process takes one over from its descriptor.
    a, b = (inherited_socket(listening_socket("127.0.0.1", port).detach()) for _ in range(2))
    seen: list[int] = []

    async def run() -> None:
        def accepted(_r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
            sock = w.get_extra_info("socket")
            seen.append(sock.getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY))
            w.close()

        servers = [await asyncio.start_server(accepted, sock=s) for s in (a, b)]
        for _ in range(8):
            _, w = await asyncio.open_connection("127.0.0.1", port)
            w.close()
        await asyncio.sleep(0.2)
        for s in servers:
            s.close()

    asyncio.run(run())
    assert len(seen) == 8 and all(seen), seen  # Nagle off: no 40 ms wait for the client's delayed ACK


def test_serve_refuses_a_port_in_use(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        r = subprocess.run([sys.executable, "-m", "service.cli", "serve", "--data-dir", str(tmp_path),
                            "--port", str(port)], capture_output=True, text=True, timeout=60,
                           env={k: v for k, v in os.environ.items() if k not in ("DATABASE_URL", "REDIS_URL")})
    assert r.returncode == 2 and f"--port: 127.0.0.1:{port} is not free" in r.stderr, r.stderr
    assert not (tmp_path / "gaitplan.db").exists()  # refused before anything was started


def test_serve_needs_at_least_one_api_process_and_a_real_port(tmp_path):
    r = subprocess.run([sys.executable, "-m", "service.cli", "serve", "--data-dir", str(tmp_path),
                        "--api-processes", "0"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--api-processes" in r.stderr and "at least 1" in r.stderr, r.stderr
    r = subprocess.run([sys.executable, "-m", "service.cli", "serve", "--data-dir", str(tmp_path),
                        "--port", "0"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--port: must be 1 to 65535" in r.stderr, r.stderr


def test_the_report_link_secret_is_written_once_and_kept_private(tmp_path):
    from service.cli import _local_secret

    first = _local_secret(tmp_path)
    path = tmp_path / "report_link_secret"
    assert len(first) >= 40 and path.stat().st_mode & 0o777 == 0o600
    assert _local_secret(tmp_path) == first  # kept across restarts
    path.write_text("")  # a file left empty (say, by a crash) is replaced, not used as a key
    assert _local_secret(tmp_path) not in ("", first)
    assert not list(tmp_path.glob(".report_link_secret.*"))
