"""The tests' Dask settings (tests/fixtures/dask_idle.py) reach Dask and never override a user's."""

from __future__ import annotations

import os

import dask.config
from dask_idle import QUIET_DASK, quiet_dask_timers


def test_the_settings_are_in_this_process_environment_and_dask_config():
    # conftest's pytest_configure set them before any test; xdist workers inherit them
    for name, value in QUIET_DASK.items():
        assert os.environ.get(name) == value, name
    assert dask.config.get("distributed.worker.profile.enabled") is False
    assert dask.config.get("distributed.admin.tick.interval") == "1s"
    assert dask.config.get("distributed.worker.memory.monitor-interval") == "1s"


def test_a_value_set_in_the_environment_is_kept(monkeypatch):
    monkeypatch.setenv("DASK_DISTRIBUTED__ADMIN__TICK__INTERVAL", "250ms")
    try:
        settings = quiet_dask_timers()
        assert settings["DASK_DISTRIBUTED__ADMIN__TICK__INTERVAL"] == "250ms"
        assert dask.config.get("distributed.admin.tick.interval") == "250ms"
    finally:
        monkeypatch.undo()
        dask.config.refresh()
    assert dask.config.get("distributed.admin.tick.interval") == "1s"
