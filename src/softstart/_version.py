"""The package version, written into every results file (``softstart_version``)."""

__version__ = "0.5.0"
