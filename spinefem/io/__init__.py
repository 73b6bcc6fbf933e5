"""Files in and out: guarded output directories, provenance, experimental data."""
