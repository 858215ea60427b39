"""Built-in datasets, one family per file; each module registers itself when its entry point loads."""
