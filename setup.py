"""Build the LocoStyle native extension `locostyle._native`.

    /usr/bin/python3 setup.py build_ext --inplace

compiles the pure-C core in native/src and the thin Python binding in binding/
into addon/locostyle/_native.abi3.so (Limited API, CPython 3.11 and newer),
linked against OpenBLAS (found with pkg-config, else -lopenblas).
"""
import glob
import os
import shlex
import subprocess

from setuptools import Extension, setup

HERE = os.path.dirname(os.path.abspath(__file__))
LIMITED_API = 0x030B0000  # CPython 3.11: the oldest Python the abi3 binary serves


def pkg_config(flag: str, default: list) -> list:
    """Return pkg-config's answer for openblas, or `default` when it has none."""
    try:
        out = subprocess.run(["pkg-config", flag, "openblas"], check=True,
                             capture_output=True, text=True).stdout
        return shlex.split(out)
    except (OSError, subprocess.CalledProcessError):
        return default


def rel(pattern: str) -> list:
    return sorted(os.path.relpath(p, HERE) for p in glob.glob(os.path.join(HERE, pattern)))


native = Extension(
    "locostyle._native",
    sources=rel("native/src/*.c") + rel("binding/*.c"),
    include_dirs=["native/include", "native/src", "binding"],
    define_macros=[("Py_LIMITED_API", hex(LIMITED_API)), ("_POSIX_C_SOURCE", "200809L")],
    py_limited_api=True,
    extra_compile_args=["-std=c11", "-O2", "-Wall", "-Wextra"] + pkg_config("--cflags", []),
    extra_link_args=pkg_config("--libs", ["-lopenblas"]) + ["-lm", "-lpthread"],
    depends=rel("native/include/*.h") + rel("native/src/*.h") + rel("binding/*.h"),
)

setup(
    name="locostyle",
    version="0.1.0",
    description="Stylistic locomotion from a neutral motion database and a few style examples",
    package_dir={"": "addon"},
    packages=["locostyle", "locostyle.blender"],
    package_data={"locostyle": ["blender_manifest.toml"]},
    ext_modules=[native],
    options={"bdist_wheel": {"py_limited_api": "cp311"}},
)
