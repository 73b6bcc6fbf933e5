"""Studies: independent load cases on rank groups, resumable case records."""
