"""Shared fixtures: ``helpers`` importable; an isolated ROS domain per test."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from helpers.ros_env import DomainLease  # noqa: E402


@pytest.fixture(scope='session')
def untrained_models_dir(tmp_path_factory) -> Path:
    """A models folder holding one untrained network under the contract name ``ecn_level``."""
    from exo_controller.core.model_io import save_model
    from exo_controller.core.ecn_torch import make_network
    folder = tmp_path_factory.mktemp('untrained') / 'models'
    save_model(folder / 'ecn_level', make_network(3), name='ecn_level', terrain='level',
               training={'command': 'pytest'}, description='test network')
    return folder


@pytest.fixture
def ros_domain(monkeypatch) -> int:
    """A free ROS_DOMAIN_ID, set (with localhost discovery) in this process's environment.

    In-process rclpy reads it at ``rclpy.init``; child processes inherit it.
    """
    lease = DomainLease()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(lease.domain_id))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    yield lease.domain_id
    lease.release()


@pytest.fixture
def rclpy_init(ros_domain):
    """rclpy initialised on the test's own domain; shut down afterwards."""
    import rclpy
    rclpy.init()
    yield ros_domain
    rclpy.try_shutdown()
