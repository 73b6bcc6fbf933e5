"""Figures: the model beside the experiments."""
