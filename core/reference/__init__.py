"""The paper's per-sample rules (and the project's limits beside them) written out in numpy:
one readable reference of each rule the compiled kernels (``core.kernels``) run.

Each function here is what its kernel computes, in the order the kernel computes it (a dot
product of three is written ``x * a + y * b + z * c``, as the kernel sums it), so the tests
hold every kernel branch to it bit for bit (``tests/core/test_*_kernels.py``; no rule needs a
tolerance). Read these to read the method; the kernels are these loops compiled.

- :mod:`core.reference.reach` -- the reach limits (spacing, spread, reach, directional reach);
- :mod:`core.reference.canvas` -- a canvas sample: map M, the depth rays, the depth within reach;
- :mod:`core.reference.edit_points` -- eq. 1 and a partial redraw of the old curve;
- :mod:`core.reference.hinge` -- a hinge: its angle, its turn, its quaternion and matrix;
- :mod:`core.reference.pose` -- the pose writer's changed rows and a hinge's cached turn.
"""
