"""pytest plugin for tests that run the emulator (load it with
``pytest_plugins = ["hw_ur5_rtde.emulator.pytest_plugin"]`` in the test module).

Every test that uses a fixture named ``emulator`` is marked ``ur_emulator`` (select or skip them
with ``-m``) and ``xdist_group("ur_emulator_ports")`` (with pytest-xdist's ``--dist loadgroup``
they all go to one worker): they bind the fixed ports 29999/30003/30004, so they must run one at
a time. Whatever the scheduling, ``launch`` also holds a cross-process file lock while an
emulator lives.
"""

from __future__ import annotations

import pytest

MARKER = "ur_emulator"
XDIST_GROUP = "ur_emulator_ports"


def pytest_configure(config):
    config.addinivalue_line(
        "markers", f"{MARKER}: runs the loopback UR controller emulator on the fixed ports "
                   "29999/30003/30004; serialised (one emulator at a time)")
    config.addinivalue_line("markers", "xdist_group(name): pytest-xdist's scheduling group")


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    for item in items:
        if "emulator" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.ur_emulator)
            item.add_marker(pytest.mark.xdist_group(XDIST_GROUP))
