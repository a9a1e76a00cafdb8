"""The physical acoustic medium (issue 12): modem presets, the fixed-point payload, the medium.

- :mod:`comms.acoustic.modems`  presets ``fsk80`` / ``psk1000`` / ``psk5000`` / ``ideal``
- :mod:`comms.acoustic.payload` the compact fixed-point frames (own-state report, intent, poll)
- :mod:`comms.acoustic.medium`  propagation, airtime, sonar equation, half-duplex, collisions,
  per-reason drop counts (pure, simulation time, from true positions)
"""
