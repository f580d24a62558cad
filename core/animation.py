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

Per region, only the keys that set the region take part: before its first key and after its
last it holds; the discrete fields (``surface``, ``canvas``) come from the latest key at or
before the time. Every key that sets a region must give it the same number of edit points.
Pure: no I/O, no clock.
"""
from __future__ import annotations

from dataclasses import dataclass, field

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


class _RegionTrack:
    """One region's keys as arrays: times (K,), values (K, n*3 + 6) = edit points, d, offset."""

    def __init__(self, name: str, times, poses, interpolation: str):
        self.name = name
        self.times = np.asarray(times, dtype=np.float64)
        self.poses = poses
        self.n = len(poses[0]["edit_points"])
        rows = []
        for p in poses:
            rows.append(np.concatenate([np.asarray(p["edit_points"], dtype=np.float64).reshape(-1),
                                        p["d"], p.get("offset", [0.0, 0.0, 0.0])]))
        self.values = np.stack(rows)
        self.has_offset = any("offset" in p for p in poses)
        self._pchip = (PchipInterpolator(self.times, self.values, axis=0, extrapolate=False)
                       if interpolation == "smooth" and len(self.times) > 2 else None)

    def at(self, t: float) -> dict:
        times = self.times
        i = int(np.searchsorted(times, t, side="right")) - 1       # latest key at or before t
        if t <= times[0]:
            value, src = self.values[0], self.poses[0]
        elif t >= times[-1]:
            value, src = self.values[-1], self.poses[-1]
        elif self._pchip is not None:
            value, src = self._pchip(t), self.poses[i]
        else:
            s = (t - times[i]) / (times[i + 1] - times[i])
            value, src = (1.0 - s) * self.values[i] + s * self.values[i + 1], self.poses[i]
        k = 3 * self.n
        out = {"surface": src["surface"], "canvas": src["canvas"],
               "d": np.maximum(value[k:k + 3], 0.0).tolist(),
               "edit_points": value[:k].reshape(self.n, 3).tolist()}
        if self.has_offset:
            out["offset"] = value[k + 3:k + 6].tolist()
        return out


@dataclass(frozen=True, eq=False)
class Animation:
    """Keyframes plus how to play them.

    Parameters
    ----------
    keys : sequence of :class:`Key` (or ``(time, state)`` pairs); sorted by time on
        construction, times unique and >= 0, poses validated.
    fps : float > 0, the default playback/export frame rate
    interpolation : ``"linear"`` or ``"smooth"``
    """

    keys: tuple
    fps: float = DEFAULT_FPS
    interpolation: str = "linear"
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
        object.__setattr__(self, "_tracks", self._build_tracks(order))

    def _build_tracks(self, order) -> dict:
        names = []
        for k in self.keys:
            names += [n for n in k.pose["regions"] if n not in names]
        tracks = {}
        for name in names:
            times, poses = [], []
            for pos, k in enumerate(self.keys):
                pose = k.pose["regions"].get(name)
                if pose is None:
                    continue
                if poses and len(pose["edit_points"]) != len(poses[0]["edit_points"]):
                    raise PoseError(f"keys[{order[pos]}].pose.regions.{name}.edit_points",
                                    f"{len(pose['edit_points'])} edit points where earlier keys have "
                                    f"{len(poses[0]['edit_points'])}")
                times.append(k.time)
                poses.append(pose)
            tracks[name] = _RegionTrack(name, times, poses, self.interpolation)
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
