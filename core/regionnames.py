"""Region names that meet: the alias table, explicit ``A=B`` maps, and the shared-region rule.

A pose or a session names regions (``lip_upper``); a character may call the same part
``upper_lip``, ``UpperLip`` or ``lips_top``. Two region names **meet** when

1. an explicit map says so (``--map A=B``: the session's / pose's region A is the character's B);
2. else they are the same name;
3. else they are in the same group of :data:`ALIASES` by their **key**: the name's words
   (split at ``_ - . :`` and lower-to-upper case changes, lower-cased, digits dropped), each
   word put through :data:`WORD_ALIASES` and a trailing plural ``s`` dropped when what is left
   is a word of the table (``corners``, ``cornerss`` -> ``corner``), taken as a set (order does
   not matter: ``upper_lip`` = ``lip_upper``).

The groups are the default character's 11 region names with the other names studios use for
them. :func:`match_regions` applies the rule; :func:`canonical_name` gives a name's group;
:func:`canonical_setup` renames the regions ``character init`` proposes onto the group names
(so a proposed ``mouth_cornerss`` or ``upper_lip`` comes out as ``mouth_corners`` /
``lip_upper``). The table is documented in ``docs/character-format.md``.
"""
from __future__ import annotations

import re

from .errors import CoreError

#: The groups: a canonical region name (the default character's) -> other names for it.
ALIASES = {
    "brow_r": ("eyebrow_r", "brow_right", "right_brow", "brow.R", "RightBrow", "brow_R"),
    "brow_l": ("eyebrow_l", "brow_left", "left_brow", "brow.L", "LeftBrow", "brow_L"),
    "lid_r": ("eyelid_r", "lid_right", "right_eyelid", "upper_lid_r", "lid.T.R", "RightEyelid"),
    "lid_l": ("eyelid_l", "lid_left", "left_eyelid", "upper_lid_l", "lid.T.L", "LeftEyelid"),
    "nose": ("nostrils", "nose_wings", "nostril"),
    "cheek_r": ("cheek_right", "right_cheek", "cheek.R", "RightCheek"),
    "cheek_l": ("cheek_left", "left_cheek", "cheek.L", "LeftCheek"),
    "lip_upper": ("upper_lip", "lip_top", "top_lip", "lip.T", "UpperLip", "lips_upper"),
    "lip_lower": ("lower_lip", "lip_bottom", "bottom_lip", "lip.B", "LowerLip", "lips_lower"),
    "mouth_corners": ("mouth_corner", "lip_corners", "corners", "mouth_ends", "MouthCorners"),
    "jaw": ("chin", "mandible", "jaw_open", "Jaw"),
}

#: Word -> the table's word for it.
WORD_ALIASES = {
    "eyebrow": "brow", "eyelid": "lid", "lips": "lip", "top": "upper", "superior": "upper",
    "bottom": "lower", "inferior": "lower", "t": "upper", "b": "lower", "left": "l", "right": "r",
    "ends": "corner", "end": "corner", "nostril": "nose", "wings": "nose", "wing": "nose",
    "mandible": "jaw", "chin": "jaw", "open": "jaw",
}


def _split(name: str) -> list:
    s = re.sub(r"([a-z0-9])([A-Z])", r"\1_\2", str(name))
    return [w for w in (p.lower().rstrip("0123456789") for p in re.split(r"[^A-Za-z0-9]+", s)) if w]


def _base_words() -> set:
    out = set()
    for c, names in ALIASES.items():
        for n in (c,) + names:
            out.update(WORD_ALIASES.get(w, w) for w in _split(n))
    return out | set(WORD_ALIASES.values())


_WORDS = _base_words()


def _word(w: str) -> str:
    w = WORD_ALIASES.get(w, w)
    stripped = w.rstrip("s")
    if stripped != w and stripped in _WORDS:
        return stripped
    if stripped != w and WORD_ALIASES.get(stripped) in _WORDS:
        return WORD_ALIASES[stripped]
    return w


def name_key(name: str) -> frozenset:
    """The key two names meet by (see the module docstring)."""
    words = {_word(w) for w in _split(name)}
    # a mouth corner is the mouth's whatever word came with it ("lip_corners", "corners")
    if "corner" in words:
        words = (words - {"lip"}) | {"mouth"}
    if "nose" in words:
        words = {"nose"} | (words & {"l", "r"})
    return frozenset(words)


_GROUP = {}
for _c, _names in ALIASES.items():
    for _n in (_c,) + _names:
        _GROUP.setdefault(name_key(_n), _c)


def canonical_name(name: str) -> str | None:
    """The group (a default region name) ``name`` belongs to, or None."""
    return _GROUP.get(name_key(name))


def parse_map(items) -> dict:
    """``["A=B", ...]`` (``--map``) -> {A: B}; CoreError naming a malformed item."""
    out = {}
    for item in items or ():
        a, sep, b = str(item).partition("=")
        if not sep or not a.strip() or not b.strip():
            raise CoreError(f"--map {item!r}: expected A=B (the session's region A is the character's B)")
        if a.strip() in out:
            raise CoreError(f"--map: region {a.strip()!r} mapped twice")
        out[a.strip()] = b.strip()
    return out


def match_regions(source, target, explicit=None) -> dict:
    """{source region: target region} for the region names ``source`` (a session's or pose's)
    and ``target`` (a character's), by the rule in the module docstring. An explicit map naming
    a region neither side has is a CoreError; a target region is matched at most once."""
    source, target = list(source), list(target)
    explicit = dict(explicit or {})
    for a, b in explicit.items():
        if a not in source:
            raise CoreError(f"--map {a}={b}: {a!r} is not a region of the session or pose "
                            f"(its regions: {', '.join(source) or 'none'})")
        if b not in target:
            raise CoreError(f"--map {a}={b}: {b!r} is not a region of the character "
                            f"(its regions: {', '.join(target) or 'none'})")
    out = dict(explicit)
    taken = set(out.values())
    for a in source:
        if a not in out and a in target and a not in taken:
            out[a] = a
            taken.add(a)
    by_group = {}
    for b in target:
        g = canonical_name(b)
        if g is not None and b not in taken:
            by_group.setdefault(g, b)
    for a in source:
        if a in out:
            continue
        g = canonical_name(a)
        b = by_group.get(g) if g is not None else None
        if b is not None and b not in taken:
            out[a] = b
            taken.add(b)
    return out


def check_shared(source, target, mapping, what: str) -> list:
    """The source regions ``mapping`` drops (a list, maybe empty); CoreError when it keeps none.
    ``what`` names the session or pose in the message."""
    source = list(source)
    dropped = [a for a in source if a not in mapping]
    if source and len(dropped) == len(source):
        raise CoreError(
            f"{what} shares no region with the character: its regions are {', '.join(source)}; "
            f"the character's are {', '.join(target) or 'none'} (names meet by the alias table, "
            "docs/character-format.md; give --map A=B where they do not)")
    return dropped


def canonical_setup(setup):
    """``setup`` (a :class:`core.character.Setup`) with each region whose name is in a group of
    :data:`ALIASES` renamed to the group's name (when no other region has it), its canvases too."""
    from dataclasses import replace
    rename, used = {}, {r.name for r in setup.regions}
    for r in setup.regions:
        g = canonical_name(r.name)
        if g is not None and g != r.name and g not in used:
            rename[r.name] = g
            used.add(g)
    if not rename:
        return setup
    regions = tuple(replace(r, name=rename.get(r.name, r.name)) for r in setup.regions)
    canvases = tuple(replace(c, name=rename.get(c.name, c.name), region=rename.get(c.region, c.region))
                     for c in setup.canvases)
    return replace(setup, regions=regions, canvases=canvases)
