"""MCAP recording (writer, channels) and replay of what the robot saw and decided."""
