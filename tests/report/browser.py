"""Open an HTML file in headless Chromium and report console errors and image loading (stdlib only).

Chromium is driven over the DevTools protocol on a websocket on 127.0.0.1 (a minimal client
below: handshake, masked text frames out, text frames in). Debian's ``chromium`` is expected at
``/usr/bin/chromium`` (``.ci/run`` installs it); tests skip when it is absent.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import socket
import struct
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-quic", "--no-first-run", "--disable-component-update", "--disable-sync",
                  "--disable-dev-shm-usage", "--window-size=1200,900")


def find_chromium() -> str | None:
    for candidate in ("/usr/bin/chromium", shutil.which("chromium"), shutil.which("chromium-browser")):
        if candidate and os.path.exists(candidate):
            return candidate
    return None


class _WebSocket:
    """Just enough of RFC 6455 for the DevTools protocol (text frames, no extensions)."""

    def __init__(self, url: str, timeout: float = 30.0):
        assert url.startswith("ws://")
        host_port, _, path = url[5:].partition("/")
        host, _, port = host_port.partition(":")
        self.sock = socket.create_connection((host, int(port)), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        request = (f"GET /{path} HTTP/1.1\r\nHost: {host_port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                   f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n")
        self.sock.sendall(request.encode())
        response = b""
        while b"\r\n\r\n" not in response:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError("websocket handshake failed")
            response += chunk
        header, _, self.buffer = response.partition(b"\r\n\r\n")
        if b" 101 " not in header.split(b"\r\n")[0]:
            raise ConnectionError(f"websocket handshake refused: {header[:200]!r}")

    def send(self, text: str) -> None:
        payload = text.encode()
        mask = os.urandom(4)
        length = len(payload)
        if length < 126:
            head = struct.pack("!BB", 0x81, 0x80 | length)
        elif length < 1 << 16:
            head = struct.pack("!BBH", 0x81, 0x80 | 126, length)
        else:
            head = struct.pack("!BBQ", 0x81, 0x80 | 127, length)
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(head + mask + masked)

    def _read(self, n: int) -> bytes:
        while len(self.buffer) < n:
            chunk = self.sock.recv(1 << 20)
            if not chunk:
                raise ConnectionError("websocket closed")
            self.buffer += chunk
        data, self.buffer = self.buffer[:n], self.buffer[n:]
        return data

    def receive(self) -> str:
        message = b""
        while True:
            first, second = self._read(2)
            length = second & 0x7F
            if length == 126:
                length = struct.unpack("!H", self._read(2))[0]
            elif length == 127:
                length = struct.unpack("!Q", self._read(8))[0]
            if second & 0x80:
                mask = self._read(4)
                payload = bytes(b ^ mask[i % 4] for i, b in enumerate(self._read(length)))
            else:
                payload = self._read(length)
            opcode = first & 0x0F
            if opcode == 0x8:
                raise ConnectionError("websocket closed by the browser")
            if opcode in (0x9, 0xA):
                continue
            message += payload
            if first & 0x80:
                return message.decode()

    def close(self):
        try:
            self.sock.close()
        except OSError:
            pass


def check_page(html_path, screenshot_path, *, timeout_s: float = 60.0, evaluate: str | None = None) -> dict:
    """Load ``html_path`` in headless Chromium; return console errors, images and the screenshot path.

    Returns ``{"errors": [str], "images": [{"alt", "complete", "naturalWidth"}], "title": str,
    "screenshot": path, "value": ...}``: ``value`` what the JavaScript expression ``evaluate``
    gives in the loaded page (a promise awaited; JSON values only), None without one.
    """
    chromium = find_chromium()
    if chromium is None:
        raise FileNotFoundError("chromium is not installed")
    profile = tempfile.mkdtemp(prefix="synergysim-chromium-")
    process = subprocess.Popen(
        [chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--remote-debugging-address=127.0.0.1",
         "--remote-debugging-port=0", "about:blank"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    socket_ = None
    try:
        port_file = Path(profile) / "DevToolsActivePort"
        deadline = time.monotonic() + timeout_s
        while not (port_file.exists() and port_file.read_text().strip()):
            if process.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("chromium did not start its DevTools endpoint")
            time.sleep(0.1)
        port = int(port_file.read_text().split()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as response:
            targets = [t for t in json.load(response) if t.get("type") == "page"]
        socket_ = _WebSocket(targets[0]["webSocketDebuggerUrl"], timeout=timeout_s)
        counter = iter(range(1, 10**9))
        errors: list[str] = []
        events: list[dict] = []

        def call(method, **params):
            message_id = next(counter)
            socket_.send(json.dumps({"id": message_id, "method": method, "params": params}))
            while True:
                message = json.loads(socket_.receive())
                if message.get("id") == message_id:
                    if "error" in message:
                        raise RuntimeError(f"{method}: {message['error']}")
                    return message.get("result", {})
                events.append(message)

        def wait_for(method):
            for index, event in enumerate(events):
                if event.get("method") == method:
                    return events.pop(index)
            while True:
                message = json.loads(socket_.receive())
                if message.get("method") == method:
                    return message
                events.append(message)

        for domain in ("Runtime", "Log", "Page"):
            call(f"{domain}.enable")
        call("Page.navigate", url=Path(html_path).resolve().as_uri())
        wait_for("Page.loadEventFired")
        images = call("Runtime.evaluate", returnByValue=True, awaitPromise=True, expression=(
            "Promise.all([...document.images].map(i => i.decode().catch(() => null)))"
            ".then(() => [...document.images].map(i => ({alt: i.alt, complete: i.complete, naturalWidth: i.naturalWidth})))"
        ))["result"]["value"]
        title = call("Runtime.evaluate", expression="document.title", returnByValue=True)["result"]["value"]
        value = None
        if evaluate is not None:
            result = call("Runtime.evaluate", expression=evaluate, returnByValue=True, awaitPromise=True)
            if "exceptionDetails" in result:
                details = result["exceptionDetails"]
                errors.append(details.get("exception", {}).get("description") or details.get("text", "exception"))
            else:
                value = result["result"].get("value")
        shot = call("Page.captureScreenshot", format="png")
        Path(screenshot_path).write_bytes(base64.b64decode(shot["data"]))
        for event in events:
            method, params = event.get("method"), event.get("params", {})
            if method == "Runtime.exceptionThrown":
                details = params.get("exceptionDetails", {})
                errors.append(details.get("exception", {}).get("description") or details.get("text", "exception"))
            elif method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
                errors.append(json.dumps(params.get("args", []))[:500])
            elif method == "Log.entryAdded" and params.get("entry", {}).get("level") == "error":
                errors.append(params["entry"].get("text", "")[:500])
        return {"errors": errors, "images": images, "title": title, "screenshot": Path(screenshot_path), "value": value}
    finally:
        if socket_ is not None:
            socket_.close()
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        shutil.rmtree(profile, ignore_errors=True)
