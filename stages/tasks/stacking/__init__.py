"""Stacking (SPEC A3): one more YCB box released onto a settled stack."""
