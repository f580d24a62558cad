"""``sketchx``: the command line of sketch-express, one thin module per command.

The top floor: it may import every part (``core``, ``devices``, ``recordings``,
``characters``, ``service``); nothing imports it.
"""

__version__ = "0.1.0"
