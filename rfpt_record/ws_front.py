"""The live view's front door: one address that serves both names of the Foxglove WebSocket protocol.

The Foxglove SDK's server speaks the protocol under its newer subprotocol name ``foxglove.sdk.v1``
and refuses a client that offers only the older ``foxglove.websocket.v1`` (HTTP 400 at the
handshake). The protocol behind the two names is the same; older Foxglove apps and clients built
on the ws-protocol libraries offer only the older name. The front door listens on the user's
address, reads each client's upgrade request, names the subprotocol the SDK speaks in it when the
client offered only the older one, forwards the request to the SDK on a loopback port, gives the
client's name back in the SDK's answer, and then copies bytes both ways unchanged (no WebSocket
frame is parsed, nothing of a client reaches the bench).

A client whose request has no end of headers within :data:`HEAD_MAX_BYTES` or
:data:`HEAD_TIMEOUT_S` is closed without an answer; any other request (a plain HTTP GET, an unknown
subprotocol) goes to the SDK as it came, which answers it.
"""
from __future__ import annotations

import socket
import threading
from typing import Callable

#: The subprotocol name the SDK accepts.
SDK_SUBPROTOCOL = b'foxglove.sdk.v1'
#: The older name of the same protocol (the ws-protocol specification's).
LEGACY_SUBPROTOCOL = b'foxglove.websocket.v1'
#: Longest upgrade request (or answer) head read [bytes].
HEAD_MAX_BYTES = 16384
#: Time a client has to send its request head [s].
HEAD_TIMEOUT_S = 5.0
#: Chunk size of the copy [bytes].
CHUNK_BYTES = 65536
_END = b'\r\n\r\n'
_HEADER = b'sec-websocket-protocol:'


def read_head(sock: socket.socket) -> tuple[bytes, bytes] | None:
    """Read up to the end of an HTTP head; ``(head incl. the blank line, bytes after it)`` or None."""
    buf = b''
    while _END not in buf:
        if len(buf) > HEAD_MAX_BYTES:
            return None
        chunk = sock.recv(4096)
        if not chunk:
            return None
        buf += chunk
    end = buf.index(_END) + len(_END)
    return buf[:end], buf[end:]


def offered_subprotocols(head: bytes) -> list[bytes]:
    """The subprotocol names of every ``Sec-WebSocket-Protocol`` header of a request head."""
    names = []
    for line in head.split(b'\r\n')[1:]:
        if line.lower().startswith(_HEADER):
            names += [n.strip() for n in line[len(_HEADER):].split(b',') if n.strip()]
    return names


def rewrite_subprotocol(head: bytes, new: bytes) -> bytes:
    """``head`` with every ``Sec-WebSocket-Protocol`` header replaced by one naming ``new``."""
    lines = head[:-len(_END)].split(b'\r\n')
    kept = [line for line in lines if not line.lower().startswith(_HEADER)]
    return b'\r\n'.join(kept + [b'Sec-WebSocket-Protocol: ' + new]) + _END


class SubprotocolFront:
    """Listen on ``(host, port)`` and hand every client to the server at ``127.0.0.1:upstream_port``.

    Parameters
    ----------
    host, port : str, int
        The public address (port 0: a free port; :meth:`start` returns it).
    upstream_port : int
        The SDK's loopback port.
    log : callable, optional
        ``log(text)`` for one line per client that connects with the older name.

    Notes
    -----
    :meth:`start` binds and accepts in a thread; each client gets two copying threads.
    :meth:`close` stops accepting and closes every connection.
    """

    def __init__(self, host: str, port: int, upstream_port: int, log: Callable[[str], None] | None = None):
        self.host, self.port, self.upstream_port = host, int(port), int(upstream_port)
        self.log = log or (lambda _text: None)
        self._listener: socket.socket | None = None
        self._socks: set = set()
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self.legacy_clients = 0

    def start(self) -> int:
        """Bind and accept; returns the port. Raises OSError when the address cannot be bound."""
        family = socket.AF_INET6 if ':' in self.host else socket.AF_INET
        lst = socket.socket(family, socket.SOCK_STREAM)
        lst.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            lst.bind((self.host, self.port))
            lst.listen(16)
        except OSError:
            lst.close()
            raise
        self._listener = lst
        self.port = lst.getsockname()[1]
        threading.Thread(target=self._accept_loop, name='foxglove-front', daemon=True).start()
        return self.port

    def _accept_loop(self) -> None:
        while not self._closed.is_set():
            try:
                client, _addr = self._listener.accept()
            except OSError:
                return
            threading.Thread(target=self._serve, args=(client,), name='foxglove-front-client', daemon=True).start()

    def _track(self, *socks) -> bool:
        with self._lock:
            if self._closed.is_set():
                return False
            self._socks.update(socks)
            return True

    def _serve(self, client: socket.socket) -> None:
        """Hand over one client: the handshake with the name the SDK speaks, then the copy."""
        upstream = None
        try:
            client.settimeout(HEAD_TIMEOUT_S)
            got = read_head(client)
            if got is None:
                return
            head, rest = got
            offered = offered_subprotocols(head)
            legacy = LEGACY_SUBPROTOCOL in offered and SDK_SUBPROTOCOL not in offered
            if legacy:
                head = rewrite_subprotocol(head, SDK_SUBPROTOCOL)
            upstream = socket.create_connection(('127.0.0.1', self.upstream_port), timeout=HEAD_TIMEOUT_S)
            if not self._track(client, upstream):
                return
            upstream.sendall(head + rest)
            if legacy:
                answer = read_head(upstream)
                if answer is None:
                    return
                reply, more = answer
                if reply.startswith(b'HTTP/1.1 101'):
                    reply = rewrite_subprotocol(reply, LEGACY_SUBPROTOCOL)
                    self.legacy_clients += 1
                    self.log(f'a client asked for {LEGACY_SUBPROTOCOL.decode()}: served (the same protocol as '
                             f'{SDK_SUBPROTOCOL.decode()})')
                client.sendall(reply + more)
            client.settimeout(None)
            upstream.settimeout(None)
            back = threading.Thread(target=self._copy, args=(upstream, client), name='foxglove-front-out', daemon=True)
            back.start()
            self._copy(client, upstream)
            back.join()
        except OSError:
            pass
        finally:
            self._drop(client, upstream)

    @staticmethod
    def _copy(src: socket.socket, dst: socket.socket) -> None:
        """Copy ``src`` to ``dst`` until either ends; then end both directions."""
        try:
            while True:
                data = src.recv(CHUNK_BYTES)
                if not data:
                    break
                dst.sendall(data)
        except OSError:
            pass
        for s in (src, dst):
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def _drop(self, *socks) -> None:
        with self._lock:
            for s in socks:
                if s is not None:
                    self._socks.discard(s)
                    s.close()

    def close(self) -> None:
        """Stop accepting; close every connection. Idempotent."""
        with self._lock:
            self._closed.set()
            socks, self._socks = list(self._socks), set()
        if self._listener is not None:
            try:
                self._listener.shutdown(socket.SHUT_RDWR)   # wakes the accepting thread
            except OSError:
                pass
            self._listener.close()
            self._listener = None
        for s in socks:
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            s.close()
