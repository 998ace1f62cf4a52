"""Shared pytest fixtures.

Every test that starts DDS uses ``ros_env`` / a private rclpy Context with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a ROS_DOMAIN_ID of its own,
so traffic stays on loopback and parallel runs do not see each other.
"""

import os
import pathlib

import pytest

# Before anything imports rclpy: loopback only, and a domain of this process.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))

ROOT = pathlib.Path(__file__).resolve().parents[1]
REALDATA = ROOT.parent / "shared" / "realdata"
FIXTURES = pathlib.Path(__file__).resolve().parent / "fixtures"


def realdata_files():
    """The real frames of ../shared/realdata, sorted; [] where the folder is absent."""
    return sorted(REALDATA.glob("*.pcd")) if REALDATA.is_dir() else []


@pytest.fixture(scope="session")
def realdata():
    files = realdata_files()
    if not files:
        pytest.skip(
            f"real frames not found at {REALDATA} (they live in the project's shared/ folder, "
            "not in a user's clone)"
        )
    return files
