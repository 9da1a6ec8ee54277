"""One of ``gaitplan serve``'s API processes: uvicorn on its own listening socket with SO_REUSEPORT.

Several processes serve the API because one Python process under load spends much of its time
handing the GIL between the event loop and its threads (benchmarks/api_latency.py: 181 req/s in
one process, 422 in two). Each binds the port itself, so the kernel spreads new connections
evenly over them; with one socket shared, as uvicorn's ``--workers`` does, the first process to
wake accepts a whole burst of keep-alive connections and keeps them.
Usage (serve starts it): python -m service.api_process HOST PORT
"""

from __future__ import annotations

import socket
import sys

import uvicorn

from .app import create_app
from .settings import get_settings
from .supervisor import die_with_parent


def listening_socket(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    # IPPROTO_TCP named, not 0: asyncio sets TCP_NODELAY only on sockets whose proto says TCP, and
    # without it Nagle holds a response's body for the client's delayed ACK (40 ms per request).
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    sock.bind((host, port))
    sock.listen(2048)
    sock.set_inheritable(False)
    return sock


def main(argv: list[str]) -> None:
    host, port = argv[0], int(argv[1])
    die_with_parent()
    sock = listening_socket(host, port)
    uvicorn.Server(uvicorn.Config(create_app(get_settings()), log_level="warning")).run(sockets=[sock])


if __name__ == "__main__":
    main(sys.argv[1:])
