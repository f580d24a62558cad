"""The mapping core of sketch-express: strokes -> curves -> joint positions.

Pure numpy: no I/O, no sockets, no clocks. Same input, same bytes out.
See docs/method.md for each rule with the paper section it comes from.
"""
