"""Shared test set-up: compiled derivative libraries go to one cache for the whole run."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session", autouse=True)
def _compiled_cache(tmp_path_factory):
    # every xdist worker's base temp shares this parent, so workers reuse each other's libraries
    if "REORIENT_CACHE_DIR" not in os.environ:
        os.environ["REORIENT_CACHE_DIR"] = str(tmp_path_factory.getbasetemp().parent / "reorient-cache")
    yield
