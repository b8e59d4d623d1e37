"""The base: errors, stop tokens, scratch folders, bounded file reading, progress and the
plugin registry."""
