"""sdfc_driver tests: put the real Python package in place of the folder pytest registers.

With --import-mode=importlib pytest registers this folder's parent (sdfc_driver/) as a
namespace package ``sdfc_driver`` (from the test's path), hiding the Python package
sdfc_driver/sdfc_driver; import the real one (PYTHONPATH, else the source tree) instead.
"""
import importlib
import pathlib
import sys

PKG_DIR = pathlib.Path(__file__).resolve().parents[1]


def _use_real_package():
    mod = sys.modules.get("sdfc_driver")
    if mod is not None and getattr(mod, "__file__", None):
        return
    sys.modules.pop("sdfc_driver", None)
    if str(PKG_DIR) not in sys.path:
        sys.path.append(str(PKG_DIR))
    real = importlib.import_module("sdfc_driver")
    if "sdfc_driver.test" in sys.modules:
        real.test = sys.modules["sdfc_driver.test"]


_use_real_package()
