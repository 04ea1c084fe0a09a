"""Placement stages: simulate perturbed task executions, then judge every placement."""
