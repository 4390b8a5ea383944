"""Any process: a model that describes itself, and what the package derives from it."""
