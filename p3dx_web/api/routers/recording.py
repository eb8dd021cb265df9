"""Recording endpoints: start/stop, list, download (mcap and foxglove-sdk, default dependencies)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import FileResponse, Response, StreamingResponse

from p3dx_web.core.schemas import Strict

router = APIRouter(prefix="/api", tags=["recording"])


class RecordingRequest(Strict):
    """Start (true) or stop (false) recording."""

    active: bool


def _service(request: Request) -> Any:
    service = getattr(request.app.state, "recording", None)
    if service is None:
        raise HTTPException(503, "recording needs mcap and foxglove-sdk, which the install "
                                 "brings: .venv/bin/pip install -e . (in the repository's "
                                 "folder)")
    return service


@router.get("/recording")
async def recording_status(request: Request) -> dict[str, Any]:
    """Whether a recording runs, its file, elapsed s, messages, drops, and the last error."""
    return dict(_service(request).status())


@router.post("/recording", responses={409: {"description": "replaying"},
                                      503: {"description": "mcap or foxglove-sdk missing"}})
async def set_recording(body: RecordingRequest, request: Request) -> dict[str, Any]:
    """Start or stop recording; answers the new status."""
    if getattr(request.app.state, "replay", None) is not None:
        raise HTTPException(409, "replaying: nothing is recorded from a replay")
    service = _service(request)
    if body.active:
        service.start()
    else:
        service.stop()
    return dict(service.status())


@router.get("/recordings")
async def recordings(request: Request) -> list[dict[str, Any]]:
    """Every recording, oldest first: name, size (bytes), start (unix s), duration (s)."""
    return list(_service(request).listing())


@router.get("/recordings/{name}", response_class=FileResponse,
            responses={404: {"description": "no such recording"}})
async def download(name: str, request: Request) -> Response:
    """One recording's bytes (only names the recorder makes, only from its directory); the
    file being written comes as far as it is flushed (readable by a non-seeking reader)."""
    from p3dx_web.recording.files import find

    service = _service(request)
    path = find(service.directory, name)
    if path is None:
        raise HTTPException(404, f"no recording called {name!r}")
    recorder = service.recorder
    if recorder is None or recorder.writer.path is None or recorder.writer.path.name != name:
        return FileResponse(path, media_type="application/octet-stream", filename=name)
    size = path.stat().st_size
    headers = {"Content-Length": str(size),
               "Content-Disposition": f'attachment; filename="{name}"'}
    return StreamingResponse(_prefix(path, size), media_type="application/octet-stream",
                             headers=headers)


def _prefix(path: Path, size: int) -> Iterator[bytes]:
    """The first size bytes of a file that is still growing."""
    with path.open("rb") as stream:
        while size > 0:
            block = stream.read(min(size, 1 << 16))
            if not block:
                return
            size -= len(block)
            yield block
