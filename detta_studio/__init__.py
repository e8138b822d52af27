"""DetTA Studio: detection → tracking → per-track person analysis → temporal filtering, over MCAP recordings."""

__version__ = "0.1.0"
