"""The farm's check stage: every planned frame exists and is a whole PNG of the plan's
size; then the preview (no ``bpy``: the preview is encoded by a Blender process)."""
from __future__ import annotations

import os
import struct
import time
import zlib
from typing import Dict, List, Optional, Sequence

from . import farm

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_problem(path: str, size: Optional[Sequence[int]] = None) -> Optional[str]:
    """None when ``path`` is a whole PNG (signature, a valid IHDR of ``size`` (width,
    height) when given, and the IEND chunk at its end: a render killed while writing
    leaves a file without it); otherwise what is wrong."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(33)
            fh.seek(0, os.SEEK_END)
            length = fh.tell()
            fh.seek(max(0, length - 12))
            tail = fh.read(12)
    except FileNotFoundError:
        return "missing"
    except OSError as exc:
        return f"unreadable ({exc.strerror})"
    if length == 0:
        return "empty"
    if head[:8] != PNG_SIGNATURE or head[12:16] != b"IHDR":
        return "not a PNG file"
    if zlib.crc32(head[12:29]) != struct.unpack(">I", head[29:33])[0]:
        return "damaged header (IHDR checksum)"
    width, height = struct.unpack(">II", head[16:24])
    if size is not None and (width, height) != (int(size[0]), int(size[1])):
        return f"{width} x {height} pixels, expected {size[0]} x {size[1]}"
    if tail[4:8] != b"IEND":
        return "truncated (no IEND chunk at the end)"
    return None


def verify(plan: dict, frames: Optional[Sequence[int]] = None) -> Dict[str, object]:
    """Check the rendered frames (all of the plan's, or ``frames``): ``{"frames": n,
    "ok": [...], "problems": {frame: reason}}``."""
    shot = plan["shot"]
    size = shot["resolution"]         # the bake stages the scene at 100 % of it
    frames = farm.all_frames(plan) if frames is None else list(frames)
    ok: List[int] = []
    problems: Dict[int, str] = {}
    for f in frames:
        why = png_problem(farm.frame_path(plan, f), size)
        if why is None:
            ok.append(f)
        else:
            problems[f] = why
    return {"frames": len(frames), "ok": ok, "problems": problems}


def chunk_frames_of(plan: dict, chunk: int) -> List[int]:
    """The frame numbers of one chunk."""
    chunks = plan["shot"]["chunks"]
    if not 0 <= chunk < len(chunks):
        raise farm.FarmError(f"chunk {chunk} does not exist (the plan has chunks 0-{len(chunks) - 1})")
    a, b = chunks[chunk]
    return list(range(a, b + 1))


def incomplete_chunks(plan: dict) -> List[int]:
    """Chunks with at least one missing or damaged frame."""
    rep = verify(plan)
    bad = set(rep["problems"])
    return [k for k, (a, b) in enumerate(plan["shot"]["chunks"]) if any(a <= f <= b for f in bad)]


def check(plan: dict, preview: bool = True, log: Optional[str] = None) -> dict:
    """The check stage: verify every frame, write the report (check.json, atomic), and
    when all frames are whole encode the preview.  ``complete`` in the report is True
    only when every frame is whole and the preview (if planned) was written."""
    shot = plan["shot"]
    t0 = time.perf_counter()
    rep = verify(plan)
    report = {"frames": rep["frames"], "whole": len(rep["ok"]),
              "problems": {str(k): v for k, v in sorted(rep["problems"].items())},
              "preview": None, "complete": False, "time": time.time()}
    if not rep["problems"] and preview and shot.get("preview"):
        code = farm.run(farm.preview_command(plan), plan, log)
        if code == 0 and os.path.isfile(shot["preview"]) and os.path.getsize(shot["preview"]) > 0:
            report["preview"] = shot["preview"]
        else:
            report["preview_error"] = f"the preview encoder exited with status {code}"
    report["complete"] = not rep["problems"] and (report["preview"] is not None or not shot.get("preview")
                                                  or not preview)
    report["seconds"] = round(time.perf_counter() - t0, 2)
    farm.write_json(shot["check"], report)
    return report


def check_done(plan: dict) -> bool:
    """Whether a check report says the shot is complete and its frames still are."""
    import json

    path = plan["shot"]["check"]
    if not os.path.isfile(path):
        return False
    with open(path, encoding="utf-8") as fh:
        rep = json.load(fh)
    return bool(rep.get("complete")) and not incomplete_chunks(plan)
