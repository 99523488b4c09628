"""Where the real camera images are (never copied into the repository): ``$LVS_REAL_DATA``, or
``../shared/data/real`` next to the repository's root. A test that needs them skips, saying so."""

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
REAL = Path(os.environ.get("LVS_REAL_DATA", REPO.parent / "shared" / "data" / "real"))


def real(folder: str) -> Path:
    """The folder of one real-image set, or skip the test with the reason."""
    d = REAL / folder
    if not d.is_dir():
        pytest.skip(f"real images {d} absent (set LVS_REAL_DATA to the folder holding {folder}/; "
                    "see the README, 'Real images')")
    return d
