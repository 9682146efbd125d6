"""MAVLink link layer.

- :mod:`.messages` — the project's message dataclasses and enums (no pymavlink).
- :mod:`.mav` — the pymavlink adapter: ``Connection``, ``HeartbeatSender``, ``read_tlog``;
  the only module of the project that imports pymavlink.
- :mod:`.mission_protocol` — ``MissionClient`` and the vehicle-side ``MissionServer``.
- :mod:`.signing` — ``SigningConfig``, ``load_key_file``.
- :mod:`.dialect_cache` — generation cache for the private dialect (``dialect/*.xml``).

See docs/protocol.md.
"""
