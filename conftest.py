"""Test-session set-up shared by every test folder.

Each pytest process gets its own ROS_DOMAIN_ID (so parallel runs do not hear each other) and
discovery stays on loopback. Child processes that tests start inherit both.
"""
import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# always overridden: env.sh exports a default domain that every shell would otherwise share
os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 100)
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("MPLBACKEND", "Agg")
