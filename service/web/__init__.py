"""The sketching studio: an HTTP + WebSocket gateway (:mod:`service.web.gateway`) that serves
the page in ``static/`` and is a ZeroMQ client of the posing server (``docs/studio.md``)."""
