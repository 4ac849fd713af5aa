"""viscover: visual coverage of large 3D scenes by a team of camera-carrying ground robots."""

__version__ = '0.1.0'
