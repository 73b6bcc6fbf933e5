"""Validation: the acceptance table and the report."""
