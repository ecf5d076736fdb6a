"""numpyro generative models of occupant identity and thermal preferences (12d and 4d)."""
