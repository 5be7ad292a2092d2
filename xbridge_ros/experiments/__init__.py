"""The thesis's experiments and the extension experiments, with their figures."""
