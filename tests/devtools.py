"""A minimal Chrome DevTools Protocol client for the browser test (standard library only).

Why not ``chromium --screenshot --virtual-time-budget``: on a loaded 2-core machine that mode
hung (chromium idle, no screenshot, the 600 s time-out reached) in two runs of two, and once in CI.
Here the page plays in real time and the test asks the page itself where the animation is, so a
slow machine only makes the wait longer, and a page that never gets there fails with what it said.

``headless_chromium(binary, width, height)`` starts chromium with ``--remote-debugging-port=0``
and yields a :class:`Page` attached to its first tab; the browser is killed on exit.
"""

import base64
import contextlib
import json
import os
import signal
import socket
import struct
import subprocess
import tempfile
import time
import urllib.request

#: The flags of a headless chromium on a machine with a closed network (no background traffic).
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--enable-unsafe-swiftshader", "--disable-quic")


class DevToolsError(RuntimeError):
    """The browser answered a command with an error, or did not answer in time."""


class Page:
    """One tab over a WebSocket: ``call(method, **params)`` returns the command's result."""

    def __init__(self, websocket_url: str, timeout_s: float):
        host_port, path = websocket_url.split("://", 1)[1].split("/", 1)
        host, port = host_port.rsplit(":", 1)
        self._socket = socket.create_connection((host, int(port)), timeout=timeout_s)
        key = base64.b64encode(b"auv-drake-tests!").decode()
        self._socket.sendall(
            (f"GET /{path} HTTP/1.1\r\nHost: {host_port}\r\nUpgrade: websocket\r\n"
             f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
             f"Sec-WebSocket-Version: 13\r\n\r\n").encode())
        response = b""
        while b"\r\n\r\n" not in response:
            chunk = self._socket.recv(4096)
            if not chunk:
                raise DevToolsError(f"the browser closed the WebSocket handshake: {response!r}")
            response += chunk
        head, self._buffer = response.split(b"\r\n\r\n", 1)
        if b" 101 " not in head.split(b"\r\n", 1)[0]:
            raise DevToolsError(f"the browser refused the WebSocket: {head[:200]!r}")
        self._next_id = 0

    def close(self):
        self._socket.close()

    def _read(self, count: int) -> bytes:
        while len(self._buffer) < count:
            chunk = self._socket.recv(1 << 20)
            if not chunk:
                raise DevToolsError("the browser closed the WebSocket")
            self._buffer += chunk
        data, self._buffer = self._buffer[:count], self._buffer[count:]
        return data

    def _message(self) -> dict:
        payload = b""
        while True:
            first, second = self._read(2)
            length = second & 0x7F
            if length == 126:
                length = struct.unpack(">H", self._read(2))[0]
            elif length == 127:
                length = struct.unpack(">Q", self._read(8))[0]
            mask = self._read(4) if second & 0x80 else None
            data = self._read(length)
            if mask:
                data = bytes(b ^ mask[i % 4] for i, b in enumerate(data))
            opcode = first & 0x0F
            if opcode == 8:
                raise DevToolsError("the browser closed the WebSocket")
            if opcode in (0, 1, 2):
                payload += data
                if first & 0x80:
                    return json.loads(payload)

    def call(self, method: str, **params):
        self._next_id += 1
        data = json.dumps({"id": self._next_id, "method": method, "params": params}).encode()
        header = bytes([0x81])
        if len(data) < 126:
            header += bytes([0x80 | len(data)])
        elif len(data) < 1 << 16:
            header += bytes([0x80 | 126]) + struct.pack(">H", len(data))
        else:
            header += bytes([0x80 | 127]) + struct.pack(">Q", len(data))
        self._socket.sendall(header + b"\0\0\0\0" + data)  # a zero mask leaves the data as is
        while True:
            message = self._message()
            if message.get("id") == self._next_id:
                if "error" in message:
                    raise DevToolsError(f"{method}: {message['error']}")
                return message.get("result", {})

    def evaluate(self, expression: str):
        """The value of a JavaScript expression in the page (None if it throws)."""
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        if "exceptionDetails" in result:
            return None
        return result.get("result", {}).get("value")

    def wait_for(self, expression: str, timeout_s: float, poll_s: float = 0.25):
        """Poll until ``expression`` is truthy in the page; its value. DevToolsError on time-out,
        with the expression's last value."""
        deadline = time.monotonic() + timeout_s
        value = None
        while time.monotonic() < deadline:
            value = self.evaluate(expression)
            if value:
                return value
            time.sleep(poll_s)
        raise DevToolsError(f"after {timeout_s:g} s the page still gives {value!r} for "
                            f"{expression}")

    def screenshot_png(self) -> bytes:
        return base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])


@contextlib.contextmanager
def headless_chromium(binary: str, width: int, height: int, timeout_s: float = 120.0):
    """Start chromium (about:blank) and yield a :class:`Page` on its tab, the viewport
    ``width`` x ``height`` CSS pixels at device scale 1."""
    # The profile is removed on exit, errors ignored: chromium's helper processes may still be
    # writing to it for a moment after the kill (a "Directory not empty" once failed CI).
    with tempfile.TemporaryDirectory(ignore_cleanup_errors=True) as profile, \
            tempfile.TemporaryFile() as errors:
        # Its own session, so that the whole process group (renderer, GPU, crashpad helpers)
        # is killed on exit; stderr to a file, never a pipe that could fill and block it.
        process = subprocess.Popen(
            [binary, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--remote-debugging-port=0",
             f"--window-size={width},{height}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=errors, start_new_session=True)

        def error_text() -> str:
            errors.seek(0)
            return errors.read().decode(errors="replace")[-2000:]
        page = None
        try:
            port_file = os.path.join(profile, "DevToolsActivePort")
            deadline = time.monotonic() + timeout_s
            while not (os.path.exists(port_file) and open(port_file).read().count("\n") >= 1):
                if process.poll() is not None:
                    raise DevToolsError(f"chromium exited ({process.returncode}): "
                                        f"{error_text()}")
                if time.monotonic() > deadline:
                    raise DevToolsError(f"chromium opened no DevTools port in {timeout_s:g} s")
                time.sleep(0.1)
            port = int(open(port_file).read().split()[0])
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list",
                                        timeout=timeout_s) as response:
                targets = json.load(response)
            tab = next(t for t in targets if t.get("type") == "page")
            page = Page(tab["webSocketDebuggerUrl"], timeout_s)
            page.call("Emulation.setDeviceMetricsOverride", width=width, height=height,
                      deviceScaleFactor=1, mobile=False)
            yield page
        finally:
            if page is not None:
                page.close()
            try:
                os.killpg(process.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            process.wait()
