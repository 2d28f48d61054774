"""Keep YADE's remote servers on loopback (imported by ``yade -L comparison.yade.loopback``).

YADE 2023.02a starts a Python prompt server (ports 9000+, a six-letter cookie)
and an XML-RPC info server (21000+) on *every* interface before it runs a
script. Imported before YADE's libraries, this module makes every TCP server
asked to bind all interfaces bind 127.0.0.1 instead. Standard library only.
"""

from __future__ import annotations

import socketserver
from typing import Any

_original_init = socketserver.TCPServer.__init__


def _loopback_init(self: socketserver.TCPServer, server_address: Any, *args: Any,
                   **kwargs: Any) -> None:
    host, port = server_address[0], server_address[1]
    if host in ("", "0.0.0.0", "::"):
        server_address = ("127.0.0.1", port, *server_address[2:])
    _original_init(self, server_address, *args, **kwargs)


socketserver.TCPServer.__init__ = _loopback_init  # type: ignore[method-assign]
