"""stealth-onboard: real-time penetration path replanning for a stealth fixed-wing UAV."""

__version__ = "0.1.0"
