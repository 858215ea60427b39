"""vprbench: benchmark visual place recognition methods on reference-query traverse pairs."""

__version__ = "0.1.0"
