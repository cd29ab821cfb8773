"""The rules ``blender --command extension validate`` applies to a blender_manifest.toml.

Written from Blender's own validator (``addons_core/bl_pkg/cli/blender_ext.py`` of
4.2-5.x, strict mode), so the manifest test fails where Blender would refuse the file
even on a machine whose Blender (3.4) has no extension system.  ``problems(data)``
returns one message per broken rule (empty: valid).
"""
from __future__ import annotations

import re

TERSE_MAX = 64  # TERSE_DESCRIPTION_MAX_LENGTH: taglines and permission texts
PERMISSIONS = {"files", "network", "clipboard", "camera", "microphone"}
PLATFORMS = {"windows-x64", "windows-arm64", "macos-x64", "macos-arm64", "linux-x64"}
ADDON_TAGS = {"3D View", "Add Curve", "Add Mesh", "Animation", "Bake", "Camera", "Compositing",
              "Development", "Game Engine", "Geometry Nodes", "Grease Pencil", "Import-Export",
              "Lighting", "Material", "Mesh", "Modeling", "Node", "Object", "Paint", "Physics",
              "Pipeline", "Render", "Rigging", "Scene", "Sculpt", "Sequencer", "System",
              "Text Editor", "Tracking", "User Interface", "UV"}
REQUIRED = {"schema_version": str, "id": str, "version": str, "name": str, "tagline": str,
            "maintainer": str, "type": str, "license": list, "blender_version_min": str}
VERSION = re.compile(r"^\d+\.\d+\.\d+(?:[-+][0-9A-Za-z.+-]+)?$")
CONTROL = re.compile(r"[\x00-\x1f\x7f]")


def terse_problem(value) -> str | None:
    """Blender's check of a short description (tagline, permission reason)."""
    if not isinstance(value, str):
        return f"a string expected, found {type(value).__name__}"
    if len(value) > TERSE_MAX:
        return f"a value no longer than {TERSE_MAX} characters expected, found {len(value)}"
    if not value.strip() or value != value.strip() or CONTROL.search(value):
        return "a non-empty string without surrounding spaces or control characters expected"
    if not (value[-1].isalnum() or value[-1] in ")]}"):
        return "alpha-numeric suffix expected, the string must not end with punctuation"
    return None


def problems(data: dict) -> list[str]:
    """Every rule of Blender's strict manifest validation that ``data`` breaks."""
    out = []
    for key, kind in REQUIRED.items():
        if key not in data:
            out.append(f"missing key '{key}'")
        elif not isinstance(data[key], kind):
            out.append(f"'{key}' must be a {kind.__name__}")
    pid = data.get("id", "")
    if isinstance(pid, str) and not (pid.isidentifier() and not pid.startswith("_") and not pid.endswith("_")
                                      and "__" not in pid):
        out.append(f"id '{pid}' is not a valid identifier (letters, digits, single underscores)")
    for key in ("schema_version", "version", "blender_version_min", "blender_version_max"):
        if isinstance(data.get(key), str) and not VERSION.match(data[key]):
            out.append(f"'{key}' must be three numbers separated by '.', found '{data[key]}'")
    if data.get("type") not in (None, "add-on", "theme"):
        out.append(f"type must be 'add-on' or 'theme', found {data['type']!r}")
    if "tagline" in data and (p := terse_problem(data["tagline"])):
        out.append(f"tagline: {p}")
    for key in ("name", "maintainer", "website"):
        if isinstance(data.get(key), str) and (not data[key].strip() or CONTROL.search(data[key])):
            out.append(f"'{key}' must be a non-empty string without control characters")
    licenses = data.get("license", [])
    if isinstance(licenses, list) and (not licenses or not all(isinstance(x, str) and x.startswith("SPDX:")
                                                               for x in licenses)):
        out.append("license must list SPDX identifiers ('SPDX:...')")
    for i, text in enumerate(data.get("copyright", [])):
        year, _, name = str(text).partition(" ")
        if not (year.isdigit() or re.fullmatch(r"\d+-\d+", year)) or not name.strip():
            out.append(f"copyright at index {i} must be 'YEAR[-YEAR] name'")
    tags = data.get("tags", [])
    if data.get("type") == "add-on" and not set(tags) <= ADDON_TAGS:
        out.append(f"unknown tags {sorted(set(tags) - ADDON_TAGS)}")
    platforms = data.get("platforms", [])
    if not isinstance(platforms, list) or not set(platforms) <= PLATFORMS:
        out.append(f"unknown platforms {platforms!r} (expected some of {sorted(PLATFORMS)})")
    perms = data.get("permissions", {})
    if not isinstance(perms, dict):
        out.append("permissions must be a table of strings")
    else:
        for key, value in perms.items():
            if key not in PERMISSIONS:
                out.append(f"permission '{key}' is not one of {sorted(PERMISSIONS)}")
            elif p := terse_problem(value):
                out.append(f"value of permission '{key}': {p}")
    return out
