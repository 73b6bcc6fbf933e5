"""The step-wise calibration of the model against ROM curves and disc pressures."""
