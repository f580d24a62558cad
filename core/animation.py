"""Animation: pose states as keyframes on a timeline, interpolated on the edit points (§5.1).

Keys are ``(time, pose state)`` (see :mod:`core.poses`). Frames between keys are interpolated
on what a pose state holds -- the normalised edit points, d and the billboard offset -- so an
interpolated frame is itself a pose state and still retargets onto any character with the same
region names. Two interpolations:

- ``"linear"``: piecewise linear between successive keys;
- ``"smooth"``: piecewise cubic Hermite with monotone (PCHIP, Fritsch-Carlson) slopes
  (:class:`scipy.interpolate.PchipInterpolator`): C1, and never overshoots the keys, so a
  point that stays inside the deformation space at every key stays inside it between keys and
  d never turns negative.

Per region, only the keys that name the region take part: before its first key and after its
last it holds. Successive keys interpolate when they agree on surface, canvas and edit point
count; otherwise the earlier key holds until the next (the region switches at the key). A key
where the region is at rest (``surface`` null) has no edit points: with a ``rest`` provider
(:func:`session_rest`, from the target character) it interpolates to and from the rest joints,
without one the region jumps at the key. Pure: no I/O, no clock.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.interpolate import PchipInterpolator

from .poses import STATE_VERSION, PoseError, validate_state

INTERPOLATIONS = ("linear", "smooth")
DEFAULT_FPS = 30.0


@dataclass(frozen=True)
class Key:
    """One keyframe: a pose state at ``time`` seconds (>= 0)."""

    time: float
    pose: dict


def _shape(entry):
    """What must match for two keys' entries to interpolate: surface, canvas, point count."""
    if entry is None or entry.get("surface") is None:
        return None
    return (entry["surface"], entry.get("canvas"), len(entry["edit_points"]), len(entry["edit_points"][0]))


def _vector(entry) -> np.ndarray:
    return np.concatenate([np.asarray(entry["edit_points"], dtype=np.float64).reshape(-1), entry["d"],
                           entry.get("offset", [0.0, 0.0, 0.0]), entry.get("normal", [0.0, 0.0, 0.0])])


def _entry(like: dict, value: np.ndarray) -> dict:
    n, dim = len(like["edit_points"]), len(like["edit_points"][0])
    k = n * dim
    out = {"surface": like["surface"]}
    if "canvas" in like:
        out["canvas"] = like["canvas"]
    out["d"] = np.maximum(value[k:k + 3], 0.0).tolist()
    if "scale" in like:
        out["scale"] = like["scale"]
    out["edit_points"] = value[:k].reshape(n, dim).tolist()
    if "offset" in like:
        out["offset"] = value[k + 3:k + 6].tolist()
    if "normal" in like:
        normal = value[k + 6:k + 9]
        norm = float(np.linalg.norm(normal))
        out["normal"] = (normal / norm).tolist() if norm > 1e-12 else like["normal"]
    return out


class _RegionTrack:
    """One region's keys. Consecutive keys whose entries have the same surface, canvas and edit
    point count form a *run* and are interpolated; across runs the earlier key holds."""

    def __init__(self, name: str, times, entries, interpolation: str, rest=None):
        self.name = name
        self.times = np.asarray(times, dtype=np.float64)
        self.entries = entries
        # rest keys (surface null) take part as the rest pose in the shape of a posed neighbour
        numeric = list(entries)
        if rest is not None:
            for i, e in enumerate(entries):
                if e.get("surface") is None:
                    like = _nearest_posed(entries, i)
                    if like is not None:
                        sub = rest(name, {**like, "d": e["d"], **({"scale": e["scale"]} if "scale" in e else {})})
                        numeric[i] = sub
        self.numeric = numeric
        self.shapes = [_shape(e) for e in numeric]
        self.run = np.zeros(len(entries), dtype=np.int64)
        for i in range(1, len(entries)):
            same = self.shapes[i] is not None and self.shapes[i] == self.shapes[i - 1]
            self.run[i] = self.run[i - 1] + (0 if same else 1)
        self._runs = {}
        for r in np.unique(self.run):
            idx = np.flatnonzero(self.run == r)
            if len(idx) < 2 or self.shapes[idx[0]] is None:
                continue
            values = np.stack([_vector(numeric[i]) for i in idx])
            pchip = (PchipInterpolator(self.times[idx], values, axis=0, extrapolate=False)
                     if interpolation == "smooth" and len(idx) > 2 else None)
            self._runs[int(r)] = (idx, values, pchip)

    def at(self, t: float) -> dict:
        times = self.times
        i = int(np.searchsorted(times, t, side="right")) - 1       # latest key at or before t
        if i < 0:
            return copy.deepcopy(self.entries[0])
        if i == len(times) - 1 or t == times[i] or self.run[i] != self.run[i + 1]:
            return copy.deepcopy(self.entries[i])                  # on a key, after the last, across runs
        idx, values, pchip = self._runs[int(self.run[i])]
        if pchip is not None:
            value = pchip(t)
        else:
            s = (t - times[i]) / (times[i + 1] - times[i])
            k = int(np.flatnonzero(idx == i)[0])
            value = (1.0 - s) * values[k] + s * values[k + 1]
        return _entry(self.numeric[i], value)


def _nearest_posed(entries, i):
    for k in sorted(range(len(entries)), key=lambda k: (abs(k - i), -k)):
        if entries[k].get("surface") is not None:
            return entries[k]
    return None


@dataclass(frozen=True, eq=False)
class Animation:
    """Keyframes plus how to play them.

    Parameters
    ----------
    keys : sequence of :class:`Key` (or ``(time, state)`` pairs); sorted by time on
        construction, times unique and >= 0, poses validated.
    fps : float > 0, the default playback/export frame rate
    interpolation : ``"linear"`` or ``"smooth"``
    rest : callable ``rest(region, like) -> entry``, optional
        The character's rest pose of ``region`` as an entry shaped like ``like`` (same surface,
        canvas, point count, d). With it a key where a region is at rest (``surface`` null)
        interpolates to and from the neighbouring keys; without it the region jumps at the
        key. See :func:`session_rest`.
    """

    keys: tuple
    fps: float = DEFAULT_FPS
    interpolation: str = "linear"
    rest: object = field(default=None, repr=False, compare=False)
    _tracks: dict = field(init=False, repr=False, default=None)

    def __post_init__(self):
        if self.interpolation not in INTERPOLATIONS:
            raise PoseError("interpolation", f"expected one of {list(INTERPOLATIONS)}, got {self.interpolation!r}")
        fps = self.fps
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not np.isfinite(fps) or fps <= 0:
            raise PoseError("fps", f"expected a number > 0, got {fps!r}")
        object.__setattr__(self, "fps", float(fps))
        keys = []
        for i, k in enumerate(self.keys):
            t, pose = (k.time, k.pose) if isinstance(k, Key) else k
            if isinstance(t, bool) or not isinstance(t, (int, float)) or not np.isfinite(t) or t < 0:
                raise PoseError(f"keys[{i}].time", f"expected a finite number >= 0, got {t!r}")
            keys.append(Key(float(t), validate_state(pose, f"keys[{i}].pose")))
        if not keys:
            raise PoseError("keys", "an animation needs at least one key")
        order = sorted(range(len(keys)), key=lambda i: keys[i].time)
        for a, b in zip(order, order[1:]):
            if keys[a].time == keys[b].time:
                raise PoseError(f"keys[{b}].time", f"two keys at the same time {keys[b].time} (keys {a} and {b})")
        keys = [keys[i] for i in order]
        object.__setattr__(self, "keys", tuple(keys))
        object.__setattr__(self, "_tracks", self._build_tracks())

    def with_rest(self, rest) -> "Animation":
        """The same animation interpolating from and to rest through ``rest(region, like)``
        (see the class docstring), e.g. :func:`session_rest` of the target character."""
        return replace(self, rest=rest)

    def _build_tracks(self) -> dict:
        names = []
        for k in self.keys:
            names += [n for n in k.pose["regions"] if n not in names]
        tracks = {}
        for name in names:
            times, poses = [], []
            for k in self.keys:
                pose = k.pose["regions"].get(name)
                if pose is not None:
                    times.append(k.time)
                    poses.append(pose)
            tracks[name] = _RegionTrack(name, times, poses, self.interpolation, self.rest)
        return tracks

    @classmethod
    def from_session_keys(cls, keys: dict, fps: float = DEFAULT_FPS, interpolation: str = "linear") -> "Animation":
        """From a posing session's ``keys`` (``{time: state}``, filled by ``set_key``)."""
        return cls(tuple(sorted(keys.items())), fps=fps, interpolation=interpolation)

    @property
    def start(self) -> float:
        return self.keys[0].time

    @property
    def end(self) -> float:
        return self.keys[-1].time

    @property
    def duration(self) -> float:
        return self.end - self.start

    @property
    def regions(self) -> tuple:
        """Names of every region some key sets, in order of first appearance."""
        return tuple(self._tracks)

    def state_at(self, t: float) -> dict:
        """The interpolated pose state at time ``t`` (held before the first / after the last key)."""
        t = float(t)
        if not np.isfinite(t):
            raise PoseError("time", f"not a finite number ({t})")
        return {"version": STATE_VERSION,
                "regions": {name: track.at(t) for name, track in self._tracks.items()}}

    def frame_times(self, fps: float | None = None) -> np.ndarray:
        """(F,) float: ``start + k / fps`` up to the last key, which is always the last frame.

        A frame closer than a thousandth of a frame to the last key is merged into it.
        """
        fps = self.fps if fps is None else float(fps)
        if not np.isfinite(fps) or fps <= 0:
            raise PoseError("fps", f"expected a number > 0, got {fps!r}")
        count = int(np.floor(self.duration * fps + 1e-9))
        times = self.start + np.arange(count + 1, dtype=np.float64) / fps
        if self.end - times[-1] > 1e-3 / fps:
            times = np.append(times, self.end)
        else:
            times[-1] = self.end
        return times

    def sample(self, fps: float | None = None) -> list:
        """``[(t, state), ...]`` at :meth:`frame_times` -- playback at any frame rate."""
        return [(float(t), self.state_at(t)) for t in self.frame_times(fps)]


def session_rest(session):
    """``rest(region, like)`` for :class:`core.posing.PosingSession` ``session``'s character.

    Returns a function giving the region's rest joints as a pose entry shaped like ``like``:
    the rest joints normalised on ``like``'s canvas (or in B, for mesh and billboard), in
    ``like``'s d and scale, completed to ``like``'s edit point count (a 1-joint region gets
    points either side of its joint, a 2-joint region the line through its two). Applying it
    gives the rest pose up to the surface projection of the method (canvas depth, tangent step).
    """
    from . import mapping

    character = session.character

    def rest(region: str, like: dict) -> dict:
        m = session.regions[region]
        scale = float(like.get("scale") or session.scale)
        d = np.asarray(like["d"], dtype=np.float64) * (session.scale / scale)
        box = mapping.deformation_space(m.box, d)
        out = {k: copy.deepcopy(v) for k, v in like.items() if k not in ("offset",)}
        if like["surface"] == "canvas":
            canvases = [c for c in character.setup.canvases if c.region == region]
            canvas = next((c for c in canvases if c.name == like.get("canvas")), canvases[0] if canvases else None)
            if canvas is None:
                raise PoseError(f"regions.{region}.canvas", "the character has no canvas for this region")
            frame = mapping.CanvasFrame(canvas.view, canvas.up)
            a, f = frame.map_coefficients(box)
            safe = np.where(a != 0, a, 1.0)
            q = np.where(a != 0, (frame.to_frame(m.rest)[:, :2] - f) / safe, 0.5)
        else:
            q = mapping.normalise_in_box(m.rest, box)
            if like["surface"] == "billboard":
                out["offset"] = [0.0, 0.0, 0.0]
        out["edit_points"] = _complete(q, len(like["edit_points"]), ends=list(m.drive) == [0, 2]).tolist()
        return out

    return rest


def _complete(q: np.ndarray, n: int, ends: bool = False) -> np.ndarray:
    """(n, dim) edit points whose driving points (eq. 1's choice; ``ends``: a two-joint region
    on the first and last, ``core.character.Region.ends``) are the t points ``q``."""
    t = len(q)
    if t == n:
        return q.copy()
    if t == 2 and ends:
        return q[0] + np.outer(np.arange(n) / (n - 1), q[1] - q[0])
    if t == 1:
        step = np.zeros(q.shape[1])
        step[0] = 0.25
        return q[0] + np.outer(np.arange(n) - (n - 1) // 2, step)
    if t == 2:
        mid = (n - 1) // 2
        return q[0] + np.outer(np.arange(n) / mid, q[1] - q[0])
    s = np.linspace(0.0, t - 1.0, n)                       # another count: resample the polyline
    lo = np.minimum(np.floor(s).astype(int), t - 2)
    frac = (s - lo)[:, None]
    return (1 - frac) * q[lo] + frac * q[lo + 1]
