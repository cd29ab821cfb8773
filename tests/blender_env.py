"""Helpers for tests that start Blender the way users do: its version, fresh user
profiles (nothing of the machine's own preferences), the add-on installed there as a
legacy add-on or as an extension, and a look at rendered PNG files."""
from __future__ import annotations

import functools
import os
import re
import shutil
import struct
import subprocess
import zlib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
BLENDER = os.environ.get("BLENDER", shutil.which("blender") or "blender")
EXTENSION_MODULE = "bl_ext.user_default.locostyle"


@functools.lru_cache(maxsize=None)
def blender_version() -> tuple[int, ...] | None:
    """(major, minor, patch) of ``$BLENDER``, None when it is not installed."""
    if not shutil.which(BLENDER):
        return None
    out = subprocess.run([BLENDER, "--version"], capture_output=True, text=True, timeout=120).stdout
    match = re.search(r"^Blender (\d+)\.(\d+)(?:\.(\d+))?", out, flags=re.M)
    assert match, f"cannot read the version of {BLENDER}: {out[-500:]}"
    return tuple(int(g or 0) for g in match.groups())


def profile_env(profile: Path, **extra: str) -> dict:
    """An environment whose Blender uses ``profile`` for every user file (preferences,
    scripts and legacy add-ons, extensions), whatever the version reads."""
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)  # a user's Blender sees no checkout
    env.update(BLENDER_USER_RESOURCES=str(profile), BLENDER_USER_CONFIG=str(profile / "config"),
               BLENDER_USER_SCRIPTS=str(profile / "scripts"), BLENDER_USER_DATAFILES=str(profile / "datafiles"))
    env.update(extra)
    return env


def install_legacy(profile: Path) -> Path:
    """Copy the add-on (with its built native module) into the profile's add-ons folder,
    as Preferences > Add-ons > Install does with the zip."""
    src = ROOT / "addon" / "locostyle"
    assert (src / "_native.abi3.so").is_file(), "build the native module first (setup.py build_ext --inplace)"
    dst = profile / "scripts" / "addons" / "locostyle"
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.tmp"))
    return dst


def build_extension_zip(out: Path) -> Path:
    """tools/build_extension.sh: the extension zip, built and validated by this Blender."""
    proc = subprocess.run(["bash", str(ROOT / "tools" / "build_extension.sh"), "--out", str(out),
                           "--blender", BLENDER], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    zips = sorted(out.glob("locostyle-*.zip"))
    assert len(zips) == 1, zips
    return zips[0]


def install_extension(zip_path: Path, profile: Path) -> subprocess.CompletedProcess:
    """``blender --command extension install-file -r user_default -e ZIP`` into ``profile``."""
    return subprocess.run([BLENDER, "--command", "extension", "install-file", "-r", "user_default", "-e",
                           str(zip_path)], capture_output=True, text=True, env=profile_env(profile), timeout=300)


def run_blender(args: list[str], env: dict | None = None, timeout: int = 600) -> subprocess.CompletedProcess:
    """Blender with ``args``; stdout and stderr together in ``.stdout``."""
    return subprocess.run([BLENDER, *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          env=env, timeout=timeout)


def read_png(path: Path) -> np.ndarray:
    """(H, W, C) uint8 pixels of an 8-bit, non-interlaced PNG (what Blender writes)."""
    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    pos, idat, header = 8, [], None
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        pos += 12 + length
    width, height, depth, color, _, _, interlace = header
    channels = {0: 1, 2: 3, 4: 2, 6: 4}[color]
    assert depth == 8 and interlace == 0, f"{path}: {depth}-bit / interlaced PNGs are not read here"
    raw = np.frombuffer(zlib.decompress(b"".join(idat)), dtype=np.uint8).reshape(height, 1 + width * channels)
    out = np.zeros((height, width * channels), dtype=np.int32)
    bpp = channels
    for y in range(height):
        kind, line = raw[y, 0], raw[y, 1:].astype(np.int32)
        up = out[y - 1] if y else np.zeros_like(line)
        if kind in (0, 2):
            out[y] = (line + (up if kind == 2 else 0)) % 256
            continue
        row = np.zeros_like(line)
        for x in range(line.size):  # Sub, Average, Paeth depend on the reconstructed left byte
            left = row[x - bpp] if x >= bpp else 0
            if kind == 1:
                row[x] = (line[x] + left) % 256
            elif kind == 3:
                row[x] = (line[x] + (left + up[x]) // 2) % 256
            else:
                upleft = up[x - bpp] if x >= bpp else 0
                p = left + up[x] - upleft
                pa, pb, pc = abs(p - left), abs(p - up[x]), abs(p - upleft)
                pred = left if pa <= pb and pa <= pc else (up[x] if pb <= pc else upleft)
                row[x] = (line[x] + pred) % 256
        out[y] = row
    return out.reshape(height, width, channels).astype(np.uint8)
