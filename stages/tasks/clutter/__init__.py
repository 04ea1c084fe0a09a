"""Placement in clutter (SPEC A2): the mustard bottle released into a cluttered YCB bin."""
