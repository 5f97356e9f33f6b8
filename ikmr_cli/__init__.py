"""ikmr: Implicit Kinodynamic Motion Retargeting for the Unitree G1."""

# The release, as pyproject.toml's version and CHANGELOG.md name it (tests/test_version.py holds the three
# together). Kept here rather than read from the installed metadata: an editable checkout can carry a
# stale build's metadata beside the package.
__version__ = "0.2.0"
