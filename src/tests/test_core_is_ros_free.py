"""The core library runs without ROS: no module but the --mode ros runner (sdfc.rosrun) imports rclpy."""
import pkgutil
import subprocess
import sys

import sdfc


def test_importing_every_core_module_but_rosrun_leaves_rclpy_unloaded():
    names = sorted(m.name for m in pkgutil.walk_packages(sdfc.__path__, "sdfc.")
                   if m.name != "sdfc.rosrun" and not m.name.endswith("__main__"))
    assert "sdfc.plant.arm" in names and "sdfc.firmware.joint_firmware" in names   # the walk found the core
    code = ("import importlib, sys\n"
            f"for n in {names!r}: importlib.import_module(n)\n"
            "print('rclpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_the_ros_runner_does_import_rclpy():
    """Contrast: the check above can see an rclpy import."""
    out = subprocess.run([sys.executable, "-c", "import sys, sdfc.rosrun; print('rclpy' in sys.modules)"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "True"
