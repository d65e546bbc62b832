"""ModeBench: a benchmark and evaluation suite for world models of mode-switching environments."""

__version__ = "0.1.0"
