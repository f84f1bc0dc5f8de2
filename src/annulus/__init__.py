"""annulus: film footage of free-flight drop tests to flight-dynamics knowledge."""

__version__ = "0.1.0"
