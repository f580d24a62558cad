"""sketch-express service floor: the ZeroMQ posing server, its protocol and its clients."""
