"""The link to the MCU: transport, framing, session, the robot API and the Python emulator."""
