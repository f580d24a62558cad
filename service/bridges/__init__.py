"""Bridges from the posing server into the tools people use: VMC/OSC (``vmc.py``), the
Blender add-on (``blender/``) and the Godot example (``godot/``); ``docs/integrations.md``."""
