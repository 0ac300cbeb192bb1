"""The one MAVLink contract of tiltsitl: every codec, constant table and link helper once.

Only this package (and the ground station's link module, ``gcs/link.py``, and ``bench/``)
imports pymavlink (``tests/test_architecture.py``); of the flight stack, only it and the process
shell (``autopilot/app.py``) import it: the core knows no wire format. The geodesy (the local
origin, NED metres to and from lat/lon/alt integers) is maths: :mod:`autopilot.geodesy`. Modules:

- :mod:`autopilot.mavlink.dialect` - the pymavlink dialect (PX4 uses ``common``) and the
  packer / parser objects (no sockets);
- :mod:`autopilot.mavlink.px4` - PX4 custom modes, COMPONENT_ARM_DISARM's force magic,
  SET_POSITION_TARGET / SET_ATTITUDE_TARGET type masks, MAV_RESULT and MAV_SEVERITY values, and
  the flight core's modes, command outcomes and text severities mapped to them;
- :mod:`autopilot.mavlink.endpoints` - ``udpin:HOST:PORT`` / ``udpout:HOST:PORT`` URLs;
- :mod:`autopilot.mavlink.hil` - the four HIL messages between the physics and the flight
  stack, each with its encode *and* decode;
- :mod:`autopilot.mavlink.gcs_link` - the flight stack's ground-station side (telemetry,
  commands, offboard, PARAM, MISSION) over a narrow protocol to the flight core;
- :mod:`autopilot.mavlink.shell` - what both process shells share: stop signals that never
  raise, atomic log files, the launcher's readiness tokens, UDP sockets bound with clear errors.
"""
