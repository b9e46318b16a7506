"""Fixtures shared by the whole test suite."""

import os
from pathlib import Path

import pytest

DEFAULT_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "datasets"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """Folder of the real logs: ``$LIDARFEAT_DATA`` or ``<repo>/../shared/datasets``.

    Tests that use it are skipped, with the reason, when the folder is absent.
    """
    path = Path(os.environ.get("LIDARFEAT_DATA", DEFAULT_DATA))
    if not path.is_dir():
        pytest.skip(f"real datasets not found at {path} (set LIDARFEAT_DATA)")
    return path


@pytest.fixture(scope="session")
def peers_dir(data_dir) -> Path:
    """Folder of FALKO's and FLIRT's keypoints, ``peers`` beside the datasets; skipped,
    with the reason, when it is absent."""
    path = data_dir.parent / "peers"
    if not path.is_dir():
        pytest.skip(f"peer keypoints not found at {path}")
    return path
