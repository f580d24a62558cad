"""The Blender add-on ``sketchx_live`` (a live link to the posing server) and its packager.

``sketchx_live/`` is the add-on itself: it runs inside Blender's Python, without the project
installed, so it has its own small protocol client (``sketchx_live/link.py``, written from
``docs/protocol.md`` like the Node.js subscriber in ``tests/node/``). ``package.py`` builds the
installable zip (``sketchx bridge blender-addon``).
"""
