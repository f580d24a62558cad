"""sketch-express service floor: ZeroMQ server, protocol, client, CLI, web UI."""

__version__ = "0.1.0"
