"""designrl: terrain-conditioned selection of modular mobile robot designs."""

__version__ = "0.1.0"
