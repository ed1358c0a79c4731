"""vibration."""
