"""NAOqi 2.8/2.9's front door, simulated for behave's tests: `tcps://` (TLS) with libqi's
authentication, in front of a plain standalone libqi session (the simulated robot's).

A 2.9 robot refuses plain TCP and wants, on its TLS port, libqi's first message — a call to
the server object (service 0, action 8, "authenticate") whose capability map carries
`auth_user` and `auth_token` — before anything else. This front does what the robot's does:
it reads that message, checks the user and the password, and then either answers with libqi's
error reply (type 3, "Authentication failed: …") and closes, or hands the connection, that first
message included, to the plain session behind it, which answers the handshake and every call
after it. The client sees one TLS connection that authenticated as a 2.9 robot's does (the
capability `RelativeEndpointURI` keeps every service call on it). The certificate and key beside
this file are for loopback tests only.

libqi's wire format (libqi src/messaging/message.hpp, src/type/binarycodec.cpp): a 28-byte
little-endian header (magic 0x42adde42, id, payload size, version u16, type u8, flags u8,
service, object, action), then the payload; a capability map is `{sm}`: a u32 count, then each
key as a string (u32 length, bytes) and each value as a dynamic (its signature as a string,
then the value).
"""
import os
import socket
import ssl
import struct
import threading
import time

HEADER = struct.Struct("<IIIHBBIII")
MAGIC = 0x42ADDE42
TYPE_CALL, TYPE_ERROR = 1, 3
SERVER_SERVICE, AUTHENTICATE = 0, 8
SCALARS = {"b": "<?", "c": "<b", "C": "<B", "w": "<h", "W": "<H", "i": "<i", "I": "<I",
           "l": "<q", "L": "<Q", "f": "<f", "d": "<d"}
HERE = os.path.dirname(os.path.abspath(__file__))


def read_exact(conn, n):
    data = b""
    while len(data) < n:
        chunk = conn.recv(n - len(data))
        if not chunk:
            raise EOFError("closed")
        data += chunk
    return data


def read_message(conn):
    """(header fields, the whole message's bytes)."""
    head = read_exact(conn, HEADER.size)
    fields = HEADER.unpack(head)
    if fields[0] != MAGIC:
        raise ValueError("not a libqi message")
    return fields, head + read_exact(conn, fields[2])


def _string(b, i):
    n = struct.unpack_from("<I", b, i)[0]
    return b[i + 4:i + 4 + n].decode("utf-8"), i + 4 + n


def _value(b, i, sig):
    if sig in SCALARS:
        fmt = SCALARS[sig]
        return struct.unpack_from(fmt, b, i)[0], i + struct.calcsize(fmt)
    if sig == "s":
        return _string(b, i)
    if sig == "m":
        inner, i = _string(b, i)
        return _value(b, i, inner)
    raise ValueError("a capability of signature %r" % sig)


def capabilities(payload):
    """A `{sm}` capability map of scalars and strings."""
    count = struct.unpack_from("<I", payload, 0)[0]
    i, out = 4, {}
    for _ in range(count):
        key, i = _string(payload, i)
        out[key], i = _value(payload, i, "m")
    return out


def error_reply(fields, text):
    """libqi's error reply to the message of `fields`: the text as a dynamic string."""
    enc = text.encode("utf-8")
    payload = struct.pack("<I", 1) + b"s" + struct.pack("<I", len(enc)) + enc
    _, mid, _, version, _, _, service, obj, action = fields
    return HEADER.pack(MAGIC, mid, len(payload), version, TYPE_ERROR, 0, service, obj, action) + payload


def _pipe(src, dst):
    try:
        while True:
            data = src.recv(65536)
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


class Front:
    """Listens on 127.0.0.1:`port` (0: a free one) with TLS; `log(user, accepted)` is told of
    every attempt (never the password)."""

    def __init__(self, backend_port, user, password, log, port=0):
        self.backend_port, self.user, self.password, self.log = backend_port, user, password, log
        self.tls = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
        self.tls.load_cert_chain(os.path.join(HERE, "test-only-tls-cert.pem"), os.path.join(HERE, "test-only-tls-key.pem"))
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind(("127.0.0.1", port))
        self.listener.listen(16)
        self.url = "tcps://127.0.0.1:%d" % self.listener.getsockname()[1]
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while True:
            raw, _ = self.listener.accept()
            threading.Thread(target=self._serve, args=(raw,), daemon=True).start()

    def _serve(self, raw):
        try:
            conn = self.tls.wrap_socket(raw, server_side=True)
        except (ssl.SSLError, OSError):
            raw.close()  # a client that does not speak TLS (a 2.5 client, plain tcp://)
            return
        try:
            fields, message = read_message(conn)
            is_auth = fields[4] == TYPE_CALL and fields[6] == SERVER_SERVICE and fields[8] == AUTHENTICATE
            caps = capabilities(message[HEADER.size:]) if is_auth else {}
            user, token = caps.get("auth_user"), caps.get("auth_token")
            if not is_auth:
                why = "Authentication failed: expected authentication, received another message"
            elif user is None or token is None:
                why = "Authentication failed: no user or password given"
            elif user != self.user or token != self.password:
                why = "Authentication failed: wrong user or password"
            else:
                why = None
            self.log(user, why is None)
            if why is not None:
                conn.sendall(error_reply(fields, why))
                time.sleep(0.2)  # as libqi's server: the reply, then the disconnection
                conn.close()
                return
            backend = socket.create_connection(("127.0.0.1", self.backend_port))
            backend.sendall(message)
            threading.Thread(target=_pipe, args=(backend, conn), daemon=True).start()
            _pipe(conn, backend)
        except (EOFError, ValueError, OSError, struct.error):
            conn.close()
