"""The measurements behind the README's tables: each a program run as ``python -P scripts study NAME``."""
