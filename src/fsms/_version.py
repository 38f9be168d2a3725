"""The fsms version, in a leaf module: anything may import it without importing fsms's API."""

__version__ = "0.1.0"
