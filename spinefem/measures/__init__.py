"""Measurements of a solved segment: disc height, bulge, pressure, stresses, ROM curves."""
