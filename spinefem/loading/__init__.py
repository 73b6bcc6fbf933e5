"""Load protocols of a segment: pure moments, rotation control, compression, swelling."""
