"""Where the team's shared data is (``../shared/data``, beside the repository) and what to say when it is not.

The benches and the tests read real images, videos, landmarks and the seed thesis's trajectories from it;
it is never copied into the repository, and a checkout without it skips or stops with this message.
"""

from __future__ import annotations

from pathlib import Path

SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def shared_data_missing(path: Path = SHARED_DATA) -> str | None:
    """None when ``path`` (the shared data, or something in it) is there; else why not, to skip or stop with."""
    if path.exists():
        return None
    return f"{path} not found: the team's shared data (real images, videos, landmarks, seed trajectories) lives in {SHARED_DATA}"
