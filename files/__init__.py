"""Files written whole or not at all (``files/atomic.py``): the one atomic writer of the project.

The lowest floor beside ``core`` (which does no I/O): it imports nothing of ours, and every
part that writes files -- the character pipeline, the recordings, the CLI -- may import it
(``docs/architecture.md``).
"""
