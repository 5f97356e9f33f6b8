"""ikmr: Implicit Kinodynamic Motion Retargeting for the Unitree G1."""

__version__ = "0.1.0"
