"""Shared fixtures. Real-data tests take ``data_dir`` and are skipped, with the reason
printed, when FITMATCH_DATA (default ../shared/data) is absent."""

from __future__ import annotations

import os

import matplotlib
import pytest

matplotlib.use("Agg")

from fitmatch.datasets import ENV_VAR, data_root  # noqa: E402


@pytest.fixture(scope="session")
def data_dir():
    root = data_root()
    if root is None:
        pytest.skip(f"real data not available: set {ENV_VAR} or place shared/data beside the checkout "
                    f"({ENV_VAR}={os.environ.get(ENV_VAR)!r})")
    return root


def pytest_collection_modifyitems(config, items):
    for item in items:
        if "data_dir" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.realdata)
