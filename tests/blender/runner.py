"""Run one file of Blender tests inside a headless Blender.

    blender -b --factory-startup --python-exit-code 1 --python tests/blender/runner.py -- FILE [NAME]

FILE is a module of functions named test_*; each is called with no argument
(a test may raise ``Skip``).  Prints one line per test and exits non-zero on
any failure, so Blender's --python-exit-code reports it.
"""
import importlib.util
import os
import sys
import traceback

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "addon"))
sys.path.insert(0, HERE)


def main() -> None:
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    path = argv[0]
    only = argv[1] if len(argv) > 1 else None
    import blutil

    spec = importlib.util.spec_from_file_location(os.path.splitext(os.path.basename(path))[0], path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    names = [n for n in sorted(vars(module)) if n.startswith("test_") and callable(getattr(module, n))]
    if only:
        names = [n for n in names if n == only]
    failed = 0
    for name in names:
        blutil.reset_scene()
        try:
            getattr(module, name)()
            print(f"BLTEST PASS {name}")
        except blutil.Skip as skip:
            print(f"BLTEST SKIP {name}: {skip}")
        except Exception:  # report every failure kind, keep running the others
            failed += 1
            traceback.print_exc()
            print(f"BLTEST FAIL {name}")
        sys.stdout.flush()
    if failed:
        raise SystemExit(1)


main()
