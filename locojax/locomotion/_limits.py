"""Size limits of synthesis, checked before any work is done.

A path spec of a few characters can ask for unbounded work: ``line 1e9`` is 7e10 frames
at 1.3 m/s and 120 fps. Synthesis holds every frame in memory (about 10 KB per frame
through the pipeline, measured: +290 MB peak RSS for 28,000 frames) and the BVH file
takes about 0.9 KB per frame, so the frame count is checked up front against
`MAX_SYNTHESIS_FRAMES`, frames = length / speed x fps, and the dense trace of the
ground-plane curve against `MAX_PATH_LENGTH_M`.
"""

import math

#: Most frames one synthesis may produce, at the model's rate or at the output rate:
#: 10 minutes of walking at 120 fps (about 0.7 GB peak memory and a 65 MB BVH file).
MAX_SYNTHESIS_FRAMES = 72_000
#: Longest path (m) traced: the curve is traced densely (5 mm steps) before it is
#: resampled, 200 points per metre. 20 km is far beyond 10 minutes at any walking speed.
MAX_PATH_LENGTH_M = 20_000.0


def check_frame_count(frames: float, what: str) -> None:
    """Raise ``ValueError`` if ``frames`` exceeds `MAX_SYNTHESIS_FRAMES`; ``what`` says
    where the count comes from (it leads the message)."""
    if not frames <= MAX_SYNTHESIS_FRAMES:  # also catches NaN
        raise ValueError(
            f"{what} is {frames:.3g} frames, more than the limit of {MAX_SYNTHESIS_FRAMES} frames "
            f"(MAX_SYNTHESIS_FRAMES, {MAX_SYNTHESIS_FRAMES / 120 / 60:g} min at 120 fps); "
            "shorten the path, or lower the frame rate (--fps)"
        )


def check_synthesis_size(length_m: float, speed: float, fps: float) -> None:
    """Refuse a path of ``length_m`` metres walked at ``speed`` m/s and sampled at ``fps``
    if it needs more than `MAX_SYNTHESIS_FRAMES` frames (length / speed x fps) or is
    longer than `MAX_PATH_LENGTH_M`. Raises ``ValueError`` naming the numbers."""
    length_m, speed, fps = float(length_m), float(speed), float(fps)
    if speed > 0 and fps > 0:
        check_frame_count(
            length_m / speed * fps, f"path of {length_m:.4g} m at {speed:.3g} m/s and {fps:g} fps"
        )
    if not length_m <= MAX_PATH_LENGTH_M:
        raise ValueError(
            f"path of {length_m:.4g} m is longer than the limit of {MAX_PATH_LENGTH_M:g} m "
            "(MAX_PATH_LENGTH_M); shorten the path"
        )


def segment_length(segment) -> float:
    """Ground-plane length (m) of a path-spec segment, or an upper bound of it.

    Lines and arcs exactly; a Bezier chain by its control polygon (which bounds the curve's
    length, and which the dense trace also uses); a polyline by its legs before rounding.
    Computed from the segment's numbers alone, before anything is traced.
    """
    name = type(segment).__name__
    if name == "Line":
        return abs(float(segment.length))
    if name == "Arc":
        return abs(float(segment.radius) * math.radians(float(segment.angle_deg)))
    points = getattr(segment, "points", None)
    if points is not None:  # Bezier and Polyline: local points after the start (0, 0)
        return polygon_length([(0.0, 0.0), *points])
    return 0.0


def check_segments_size(segments, speed: float, fps: float) -> None:
    """`check_synthesis_size` for a list of path-spec segments (their `segment_length`);
    a segment with its own ``speed`` attribute is counted at that speed."""
    frames = 0.0
    length = 0.0
    for seg in segments:
        s = segment_length(seg)
        length += s
        v = getattr(seg, "speed", None) or speed
        if v > 0 and fps > 0:
            frames += s / float(v) * float(fps)
    check_synthesis_size(length, speed, fps)
    check_frame_count(frames, f"path of {length:.4g} m at {fps:g} fps")


def polygon_length(points) -> float:
    """Length (m) of the polygon through ``points`` (k, 2): a bound on the length of a
    Bezier chain with these control points, or the length of a polyline before rounding."""
    total = 0.0
    for (x0, z0), (x1, z1) in zip(points[:-1], points[1:]):
        total += math.hypot(float(x1) - float(x0), float(z1) - float(z0))
    return total
