"""The daemon as a service: wiring of the rooms, systemd notification, logging and stats."""
