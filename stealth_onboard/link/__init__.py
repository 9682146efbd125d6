"""MAVLink link layer: the project's message types on the wire, and the protocols it speaks.

- :mod:`.messages` — the project's message dataclasses and enums (no pymavlink).
- :mod:`.dialect` — our private dialect (``dialect/stealth_onboard.xml``): generated with
  pymavlink's mavgen into the cache of :mod:`.dialect.cache`, loaded, attached to a pymavlink
  connection; the only module of the project that imports pymavlink.
- :mod:`.codec` — our dataclasses to and from pymavlink message objects (``encode``, ``decode``).
- :mod:`.connection` — ``Connection`` (one link: send, receive, counters) and ``HeartbeatSender``.
- :mod:`.tlog` — telemetry logs: ``TlogWriter``, ``read_tlog``.
- :mod:`.signing` — ``SigningConfig``, ``load_key_file``.
- :mod:`.mission_client` — ``MissionClient`` (the daemon's side of the mission protocol).
- :mod:`.mission_server` — ``MissionServer`` (the vehicle's side, served by the simulator).
- :mod:`.mission_common` — the item forms both sides convert between.
- :mod:`.lockstep` — a participant's side of the lock-step protocol.

Import from the submodules (``from stealth_onboard.link.connection import Connection``): this
package imports none of them, so importing :mod:`.messages` does not pull in pymavlink.
See docs/protocol.md.
"""
