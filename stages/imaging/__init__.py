"""Imaging stages: synthetic Kinect depth of every outcome and the network inputs made from it."""
