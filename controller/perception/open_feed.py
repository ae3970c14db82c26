"""Pick the hand feed for a source spec: a replay for ``replay:PATH``, the live feed for everything else."""

from __future__ import annotations

from controller.clock import Clock
from controller.perception.feed import FrameReader, HandFeed
from controller.perception.live_feed import LiveFeed
from controller.perception.replay_feed import ReplayFeed
from controller.perception.sources import parse_source
from controller.profile import Profile


def open_feed(
    source_spec: str,
    profile: Profile,
    clock: Clock,
    start_s: float | None,
    *,
    reader: FrameReader,
    receiver_priority: int = 0,
    preview_width_px: int = 0,
) -> HandFeed:
    """A feed for ``webcam:N``, ``video:PATH``, ``images:PATH``, ``replay:PATH`` or a bare path.

    ``start_s=None``: the source's first frame is placed when the feed is started. ``preview_width_px`` > 0:
    a live feed also offers downscaled JPEGs of its images (``LiveFeed.preview``, for the live view).
    """
    spec = parse_source(source_spec)
    if spec.kind == "replay":
        return ReplayFeed(spec.target, start_s, reader=reader)
    return LiveFeed(
        source_spec,
        profile,
        clock,
        start_s,
        reader=reader,
        receiver_priority=receiver_priority,
        preview_width_px=preview_width_px,
    )
