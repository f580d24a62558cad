"""A character the server poses: its slot (session, sequence counter, leader, open strokes).

One :class:`CharacterSlot` per loaded character name; the server's tables of characters hold
these. A follower's region names (the leader's region -> its own, ``core.regionnames``) are
matched once per pair of sessions (:func:`region_names`).
"""
from __future__ import annotations

import collections
import re

from core.transforms import JointFrames

from . import protocol as P
from .limits import Cap
from .protocol import RigDescription

#: What a character may be named (``add_character``, ``load_character``'s ``name``).
NAME_RE = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")


class CharacterSlot:
    """One character being posed: its session, its sequence counter, who it follows."""

    def __init__(self, name, character, session, max_sources: int = 4096):
        self.name, self.character, self.session = name, character, session
        self.frames = JointFrames.of_rig(character.rig)   # rest rotations: local transforms
        self.description = RigDescription.of_character(character, self.frames)
        self.rig = self.description.rig
        self.spec = None          # what it was loaded from ("default" or a path), for status
        self.seq = 0
        self.t = 0.0              # source time of the last applied event
        self.ts = 0.0             # server receive time of the last applied event
        self.last_t = Cap(max_sources)  # source -> last accepted source time (bounded, LRU)
        self.open = collections.OrderedDict()  # (source, stroke) -> (receive time, last sample)
        self.open_per_source = collections.Counter()  # source -> strokes open
        self.leader = None        # name of the character this one follows, or None
        # the topics published only while subscribed (service.subscriptions)
        self.local_topic = P.topic_for(name, local=True)
        self.echo_topic = P.echo_topic_for(name)
        self.blend_topic = P.blend_topic_for(name)
        self._blend = None        # core.blendshapes.BlendRig, made when first wanted
        self._region_names = None  # (leader session, own session, {leader region: own region})

    def blend_rig(self):
        if self._blend is None:
            from core.blendshapes import BlendRig
            self._blend = BlendRig(self.character)
        return self._blend


def region_names(leader: CharacterSlot, follower: CharacterSlot) -> dict:
    """{leader region: follower region} by the region alias table (``core.regionnames``),
    made once per pair of sessions."""
    cached = follower._region_names
    if cached is None or cached[0] is not leader.session or cached[1] is not follower.session:
        from core.regionnames import match_regions
        cached = follower._region_names = (leader.session, follower.session,
                                           match_regions(leader.session.regions, follower.session.regions))
    return cached[2]


def rotations(pose):
    """A pose's (J, 4) world-from-rest rotations, or None (all identity; poses without them)."""
    return getattr(pose, "rotations", None)
