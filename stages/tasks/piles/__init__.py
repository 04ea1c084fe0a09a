"""Piles of heavy objects (SPEC B): dropped one by one into a loose pile."""
