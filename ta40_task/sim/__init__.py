"""Simulation: the URDF generator (pure Python) and the PyBullet adapter (``bullet``)."""
