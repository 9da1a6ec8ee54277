"""One of ``gaitplan serve``'s API processes: uvicorn on a listening socket of its own.

Several processes serve the API because one Python process under load spends much of its time
handing the GIL between the event loop and its threads (``benchmarks/load.py`` measures one
process against two). serve binds one socket per process with SO_REUSEPORT and passes it
down (``pass_fds``), so the kernel spreads new connections evenly over the processes; with one
socket shared, as uvicorn's ``--workers`` does, the first process to wake accepts a whole burst
of keep-alive connections and keeps them. A restarted process takes over its predecessor's
socket, so the connections queued on it meanwhile are served, not refused.
Usage (serve starts it): python -m service.api_process FD
"""

from __future__ import annotations

import socket
import sys

import uvicorn

from .app import create_app
from .settings import get_settings


def listening_socket(host: str, port: int) -> socket.socket:
    """Bound and listening, SO_REUSEPORT, inheritable (serve keeps it for the process's life)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    # IPPROTO_TCP named, not 0: asyncio sets TCP_NODELAY only on sockets whose proto says TCP, and
    # without it Nagle holds a response's body for the client's delayed ACK (40 ms per request).
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    sock.bind((host, port))
    sock.listen(2048)
    sock.set_inheritable(True)
    return sock


def inherited_socket(fd: int) -> socket.socket:
    """The socket serve passed down; family, type and protocol are read back from the descriptor."""
    return socket.socket(fileno=fd)


def main(argv: list[str]) -> None:
    sock = inherited_socket(int(argv[0]))
    settings = get_settings()
    uvicorn.Server(uvicorn.Config(create_app(settings), log_level="warning",
                                  proxy_headers=bool(settings.trusted_proxies),
                                  forwarded_allow_ips=settings.trusted_proxies or None)).run(sockets=[sock])


if __name__ == "__main__":
    main(sys.argv[1:])
