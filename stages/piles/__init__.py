"""Pile stages: the extraction effort of every object of a pile, from simulation and from perception."""
