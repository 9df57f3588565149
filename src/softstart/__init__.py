"""softstart: smooth start-up torque profiles for hydraulic forest-crane winches."""

__version__ = "0.1.0"
