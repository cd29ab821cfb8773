"""LocoStyle as a Blender 4.2+ extension: the manifest meets Blender's limits, Blender's
own validator accepts it, and the zip built by tools/build_extension.sh installs into a
fresh user profile and enables (module ``bl_ext.user_default.locostyle``).

The manifest rules run everywhere; the tests that need the extension system skip on
Blender 3.x with the reason (CI runs them in the Debian 13 and unstable chroots,
.ci/blender_chroot.sh)."""
import json
import shutil
import tomllib

import pytest

import blender_env as be
import manifest_rules

MANIFEST = be.ROOT / "addon" / "locostyle" / "blender_manifest.toml"


def _manifest() -> dict:
    return tomllib.loads(MANIFEST.read_text())


def _needs_extensions():
    version = be.blender_version()
    if version is None:
        pytest.skip("blender is not installed")
    if version < (4, 2):
        pytest.skip(f"Blender {'.'.join(map(str, version))} has no extension system (4.2+); "
                    "CI runs this in the chroots of .ci/blender_chroot.sh")


def test_manifest_meets_blenders_limits():
    import locostyle

    data = _manifest()
    assert manifest_rules.problems(data) == []
    assert data["id"] == "locostyle" and data["type"] == "add-on" and data["platforms"] == ["linux-x64"]
    assert data["version"] == ".".join(str(v) for v in locostyle.bl_info["version"])
    assert tuple(int(x) for x in data["blender_version_min"].split(".")) >= (4, 2, 0)


@pytest.mark.parametrize("change,expected", [
    ({"permissions": {"files": "Read motion capture and style libraries, write .blend, BVH and FBX files"}},
     "value of permission 'files': a value no longer than 64 characters expected, found 72"),
    ({"tagline": "Stylish walks."}, "tagline: alpha-numeric suffix expected"),
    ({"permissions": {"disk": "Read files"}}, "permission 'disk' is not one of"),
    ({"platforms": ["linux-x86_64"]}, "unknown platforms"),
    ({"tags": ["Crowds"]}, "unknown tags ['Crowds']"),
    ({"blender_version_min": "4.2"}, "'blender_version_min' must be three numbers"),
    ({"id": "loco__style"}, "is not a valid identifier"),
    ({"license": ["GPL-3.0-or-later"]}, "license must list SPDX identifiers"),
])
def test_the_rules_refuse_what_blender_refuses(change, expected):
    """Each rule can fail: the old 72-character permission text (which Blender 4.3
    refused) and other broken fields are reported."""
    data = {**_manifest(), **change}
    found = manifest_rules.problems(data)
    assert any(expected in p for p in found), found


def test_blender_validates_the_manifest(tmp_path):
    """``blender --command extension validate`` accepts our manifest, and refuses the
    same manifest with a 72-character permission text: Blender and our rules agree."""
    _needs_extensions()
    ok = be.run_blender(["--command", "extension", "validate", str(MANIFEST.parent)], timeout=300)
    assert ok.returncode == 0 and "Success" in ok.stdout, ok.stdout[-3000:]
    broken = tmp_path / "locostyle"
    broken.mkdir()
    text = MANIFEST.read_text().replace(_manifest()["permissions"]["files"],
                                        "Read motion capture and style libraries, write .blend, BVH and FBX files")
    (broken / "blender_manifest.toml").write_text(text)
    (broken / "__init__.py").write_text("")
    bad = be.run_blender(["--command", "extension", "validate", str(broken)], timeout=300)
    assert bad.returncode != 0 and "64 characters" in bad.stdout, bad.stdout[-3000:]
    assert manifest_rules.problems(tomllib.loads(text)), "our rules accept what Blender refused"


@pytest.fixture(scope="module")
def extension_zip(tmp_path_factory):
    _needs_extensions()
    return be.build_extension_zip(tmp_path_factory.mktemp("dist"))


def test_zip_holds_the_add_on_and_its_native_module(extension_zip):
    import zipfile

    names = set(zipfile.ZipFile(extension_zip).namelist())
    assert {"blender_manifest.toml", "__init__.py", "_native.abi3.so", "blender/compat.py",
            "blender/batch.py"} <= names, sorted(names)
    assert not [n for n in names if "__pycache__" in n or n.endswith((".pyc", ".tmp"))]


def test_zip_installs_and_enables_in_a_fresh_profile(extension_zip, tmp_path):
    profile = tmp_path / "profile"
    installed = be.install_extension(extension_zip, profile)
    assert installed.returncode == 0, installed.stdout[-3000:] + installed.stderr[-3000:]
    files = list((profile / "extensions" / "user_default" / "locostyle").glob("*"))
    assert any(f.name == "_native.abi3.so" for f in files), files
    # a new session with that profile: the extension is enabled from the preferences
    probe = tmp_path / "probe.json"
    code = ("import bpy, addon_utils, json, sys\n"
            f"mod = sys.modules.get({be.EXTENSION_MODULE!r})\n"
            "from importlib import import_module\n"
            "compat = import_module(mod.__name__ + '.blender.compat') if mod else None\n"
            f"json.dump({{'enabled': addon_utils.check({be.EXTENSION_MODULE!r})[1],\n"
            "           'operators': [n for n in ('generate', 'batch', 'import_bvh') if hasattr(bpy.types, 'LOCOSTYLE_OT_' + n)],\n"
            "           'scene_prop': hasattr(bpy.types.Scene, 'locostyle'),\n"
            "           'module': compat.addon_module() if compat else None,\n"
            "           'legacy_name_loaded': 'locostyle' in sys.modules,\n"
            f"           'native': hasattr(mod, 'BVHError') if mod else False}}, open({str(probe)!r}, 'w'))\n")
    proc = be.run_blender(["-b", "--python-exit-code", "1", "--python-expr", code], env=be.profile_env(profile))
    assert proc.returncode == 0 and probe.is_file(), proc.stdout[-3000:]
    facts = json.loads(probe.read_text())
    assert facts == {"enabled": True, "operators": ["generate", "batch", "import_bvh"], "scene_prop": True,
                     "module": be.EXTENSION_MODULE, "legacy_name_loaded": False, "native": True}, facts


def test_a_profile_without_the_extension_has_none_of_it(tmp_path):
    """The probe above can fail: a fresh profile with nothing installed shows no LocoStyle."""
    _needs_extensions()
    proc = be.run_blender(["-b", "--python-exit-code", "1", "--python-expr",
                           "import bpy, sys; print('LOCOSTYLE_OT_batch' if hasattr(bpy.types, 'LOCOSTYLE_OT_batch') "
                           "else 'absent', [m for m in sys.modules if m.endswith('locostyle')])"],
                          env=be.profile_env(tmp_path / "empty"))
    assert proc.returncode == 0 and "absent []" in proc.stdout, proc.stdout[-2000:]
    shutil.rmtree(tmp_path / "empty", ignore_errors=True)
