"""The web console: live annotated view, the tuner's mask, behaviour switches, e-stop, status; on aiohttp.

aiohttp because it is one library that is both the server and the event loop, streams a
``multipart/x-mixed-replace`` response natively and runs in a thread of its own (no ASGI server to
add). The pipeline never waits for it: the console reads the pipeline's latest frame result, and
JPEG encoding happens only for a connected viewer (on a worker thread, OpenCV releases the GIL), at
most ``web.stream_fps`` per viewer; one encoded frame serves every viewer of that frame. A slow client
gets the newest frame when its last one has gone out: frames are dropped, never queued.

Every route is fixed (no file path comes from a request). Changes (``POST /api``) go through the
control core like ``rovi ctl``'s; on an address other than loopback they need the token.
"""

from __future__ import annotations

import asyncio
import ipaddress
import json
import logging
import os
import secrets
import socket
import threading
import time
from pathlib import Path

import cv2
import numpy as np

from rovi.control.core import CHANGES, ControlCore, Who
from rovi.errors import ControlError, RoviError

log = logging.getLogger("rovi.control")

STATIC = Path(__file__).resolve().parent / "static"
FILES = {"index.html": "text/html", "console.js": "application/javascript", "console.css": "text/css"}
BOUNDARY = "rovi-frame"
POLL_S = 0.01  # how often a stream looks for a new frame
SEND_BUFFER = 128 * 1024  # bytes the kernel may hold for one stream viewer


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def load_token(configured: str | None, token_file: str) -> str:
    """The configured token, else the one kept in ``token_file`` (made, mode 0600, on first start)."""
    if configured:
        return configured
    path = Path(token_file)
    try:
        text = path.read_text().strip()
        if text:
            return text
    except FileNotFoundError:
        pass
    except OSError as exc:
        raise RoviError(f"web.token_file: cannot read {path}: {exc.strerror or exc}") from None
    token = secrets.token_urlsafe(24)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(token + "\n")
    except OSError as exc:
        raise RoviError(f"web.token_file: cannot create {path}: {exc.strerror or exc} (or set web.token)") from None
    return token


class Frames:
    """Encoded JPEGs of the latest frame, annotated or as a colour's mask, made once per frame and kind."""

    def __init__(self, core: ControlCore, quality: int):
        self.core = core
        self.quality = quality
        self._cache: dict[tuple, tuple[int, bytes]] = {}
        self._lock = threading.Lock()
        self.encoded = 0  # JPEGs made (a figure for the docs: none while nobody watches)
        self._draw_failed: set[str] = set()  # detectors whose draw() raised: logged once each

    def seq(self) -> int | None:
        latest = self.core.pipeline.latest
        return latest.seq if latest is not None and latest.image is not None else None

    def jpeg(self, kind: str, color: str | None = None, file: str | None = None) -> tuple[int, bytes] | None:
        latest = self.core.pipeline.latest
        if latest is None or latest.image is None:
            return None
        key = (kind, color, file, self.core.tuner.generation if kind == "mask" else 0)
        with self._lock:
            hit = self._cache.get(key)
            if hit is not None and hit[0] == latest.seq:
                return hit
        if kind == "mask":
            image = self.core.tuner.mask(self.core.tuner.file(file), color, latest.image)
        else:
            image = self.annotate(latest)
        ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
        if not ok:
            return None
        out = (latest.seq, data.tobytes())
        with self._lock:
            self.encoded += 1
            self._cache = {k: v for k, v in self._cache.items() if v[0] == latest.seq}  # older frames go
            self._cache[key] = out
        return out

    def annotate(self, latest) -> np.ndarray:
        from rovi.vision.base import put_label

        out = latest.image.copy()
        decision = self.core.pipeline.decision
        # first, at the top of the status column: the detectors' own status labels stack below it
        put_label(out, "console", f"{self.core.state()}  {decision.source if decision else 'none'}  seq {latest.seq}",
                  (40, 40, 40))
        for d in list(self.core.daemon.pool.detectors):
            mine = [x for x in latest.detections if x.detector == d.name]
            if mine:
                try:
                    out = d.draw(out, mine)
                except Exception:  # a detector's drawing must not end the stream; said once per detector
                    if d.name not in self._draw_failed:
                        self._draw_failed.add(d.name)
                        log.exception("live view: %s's draw() failed; its marks are left out", d.name)
        return out


class WebConsole:
    def __init__(self, core: ControlCore, cfg):
        from aiohttp import web  # only a config that enables the console needs aiohttp

        self.core, self.cfg, self._web = core, cfg, web
        self.frames = Frames(core, cfg.jpeg_quality)
        self.token = None if is_loopback(cfg.host) else load_token(cfg.token, cfg.token_file)
        if cfg.token and self.token is None:
            self.token = cfg.token  # a configured token is asked for on loopback too
        self.viewers = 0
        self._loop = asyncio.new_event_loop()
        self._started = threading.Event()
        self._error: BaseException | None = None
        self._stopping: asyncio.Event | None = None
        self._thread = threading.Thread(target=self._serve, name="web-console", daemon=True)
        self._thread.start()
        self._started.wait(10)
        if self._error is not None:
            raise RoviError(f"web: cannot listen on {cfg.host}:{cfg.port}: {self._error}") from None
        host = f"[{cfg.host}]" if ":" in cfg.host else cfg.host
        self.url = f"http://{host}:{self.port}/"

    # ------------------------------------------------------------------ server

    def _app(self):
        web = self._web
        app = web.Application(client_max_size=64 * 1024)
        app.router.add_get("/", self._file("index.html"))
        for name in FILES:
            app.router.add_get(f"/static/{name}", self._file(name))
        app.router.add_get("/api/status", self._status)
        app.router.add_get("/api/path", self._path)
        app.router.add_get("/api/thresholds", self._thresholds)
        app.router.add_post("/api", self._call)
        app.router.add_get("/stream.mjpg", self._stream)
        app.router.add_get("/mask.mjpg", self._stream)
        app.router.add_get("/snapshot.jpg", self._snapshot)
        app.router.add_get("/mask.jpg", self._snapshot)
        return app

    def _serve(self) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._main())
        except BaseException as exc:
            self._error = exc
            self._started.set()

    async def _main(self) -> None:
        web = self._web
        runner = web.AppRunner(self._app(), access_log=None, handle_signals=False, shutdown_timeout=1.0)
        await runner.setup()
        try:
            site = web.TCPSite(runner, self.cfg.host, self.cfg.port)
            await site.start()
            self.port = site._server.sockets[0].getsockname()[1]
            self._stopping = asyncio.Event()
            self._started.set()
            await self._stopping.wait()
        finally:
            await runner.cleanup()

    def close(self) -> None:
        if self._stopping is not None and self._loop.is_running():
            self._loop.call_soon_threadsafe(self._stopping.set)
        self._thread.join(5)

    # ------------------------------------------------------------------ routes

    def _file(self, name: str):
        body = (STATIC / name).read_bytes()  # read once: the files are the package's own
        kind = FILES[name]

        async def handler(request):
            return self._web.Response(body=body, content_type=kind, headers={"Cache-Control": "no-cache"})

        return handler

    def _json(self, obj, status: int = 200):
        return self._web.Response(text=json.dumps(obj, default=str), status=status, content_type="application/json")

    async def _run(self, request_obj: dict, who: Who):
        return await asyncio.get_running_loop().run_in_executor(None, self.core.handle, request_obj, who)

    async def _status(self, request):
        out = await self._run({"op": "status"}, Who("web", "status"))
        out["web"] = {"viewers": self.viewers, "encoded": self.frames.encoded, "token_needed": self.token is not None}
        return self._json(out)

    async def _path(self, request):
        return self._json(await self._run({"op": "path"}, Who("web", "status")))

    async def _thresholds(self, request):
        try:
            return self._json(await self._run({"op": "thresholds", "file": request.query.get("file")},
                                              Who("web", "status")))
        except ControlError as exc:
            return self._json({"ok": False, "error": str(exc), "field": exc.field}, 400)

    async def _call(self, request):
        try:
            body = await request.json()
        except (ValueError, self._web.HTTPRequestEntityTooLarge):
            return self._json({"ok": False, "error": "request: expected a JSON object", "field": "request"}, 400)
        if not isinstance(body, dict):
            return self._json({"ok": False, "error": "request: expected a JSON object", "field": "request"}, 400)
        if self.token is not None and body.get("op") in CHANGES:
            given = request.headers.get("X-Rovi-Token") or body.get("token") or ""
            if not isinstance(given, str) or not secrets.compare_digest(given.encode(), self.token.encode()):
                return self._json({"ok": False, "error": "token: changes need the console token "
                                   "(open the console as /#token=TOKEN)", "field": "token"}, 403)
        client = body.get("client")
        name = client if isinstance(client, str) and client.isprintable() and len(client) <= 64 else "browser"
        peer = request.remote or "?"
        try:
            result = await self._run(body, Who("web", f"{name} ({peer})"))
        except ControlError as exc:
            return self._json({"ok": False, "error": str(exc), "field": exc.field}, 400)
        except RoviError as exc:
            return self._json({"ok": False, "error": str(exc), "field": None}, 500)
        return self._json({"ok": True, "result": result})

    def _kind(self, request) -> tuple[str, str | None, str | None]:
        if request.path.startswith("/mask"):
            color = request.query.get("color")
            f = self.core.tuner.file(request.query.get("file"))  # ControlError on a file no detector uses
            f.get(color)
            return "mask", color, request.query.get("file")
        return "live", None, None

    async def _encode(self, kind, color, file):
        return await asyncio.get_running_loop().run_in_executor(None, self.frames.jpeg, kind, color, file)

    async def _snapshot(self, request):
        try:
            kind, color, file = self._kind(request)
        except ControlError as exc:
            return self._json({"ok": False, "error": str(exc), "field": exc.field}, 400)
        got = await self._encode(kind, color, file)
        if got is None:
            return self._json({"ok": False, "error": "no frame yet", "field": None}, 503)
        return self._web.Response(body=got[1], content_type="image/jpeg", headers={"Cache-Control": "no-store"})

    async def _stream(self, request):
        try:
            kind, color, file = self._kind(request)
        except ControlError as exc:
            return self._json({"ok": False, "error": str(exc), "field": exc.field}, 400)
        response = self._web.StreamResponse(headers={
            "Content-Type": f"multipart/x-mixed-replace; boundary={BOUNDARY}", "Cache-Control": "no-store"})
        await response.prepare(request)
        sock = request.transport.get_extra_info("socket") if request.transport is not None else None
        if sock is not None:
            # the kernel would otherwise buffer megabytes (seconds of frames) for a slow viewer: keep
            # about two frames in flight, so write() waits and the next frame sent is the newest
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER)
        period = 1.0 / self.cfg.stream_fps
        sent_seq, sent_gen, next_t = None, None, 0.0
        self.viewers += 1
        try:
            while not self._stopping.is_set():
                now = time.monotonic()
                gen = self.core.tuner.generation
                if now < next_t or (self.frames.seq() == sent_seq and (kind != "mask" or gen == sent_gen)):
                    await asyncio.sleep(max(POLL_S, next_t - now) if now < next_t else POLL_S)
                    continue
                try:
                    got = await self._encode(kind, color, file)
                except ControlError:  # the colour was deleted or renamed under this mask stream
                    break
                if got is None:
                    await asyncio.sleep(period)
                    continue
                sent_seq, sent_gen, next_t = got[0], gen, now + period
                # write() waits while the client's socket is full: a slow client gets the newest frame next
                await response.write(b"--" + BOUNDARY.encode() + b"\r\nContent-Type: image/jpeg\r\nContent-Length: "
                                     + str(len(got[1])).encode() + b"\r\n\r\n" + got[1] + b"\r\n")
        except (ConnectionError, RuntimeError):
            pass  # the viewer went away (or the server is stopping)
        finally:
            self.viewers -= 1
        return response
