"""The extreme-scene matrices (cases and their measurement), shared by their tests and the studies that print their tables."""
