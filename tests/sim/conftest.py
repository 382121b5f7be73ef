"""Shared fixtures of the hsr.sim tests."""

from __future__ import annotations

import pytest


@pytest.fixture
def client():
    """A fresh pybullet DIRECT client, disconnected afterwards."""
    import pybullet as p

    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(physicsClientId=cid)
