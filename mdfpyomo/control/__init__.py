"""Controllers: the NMPC of problem (17) on a kept PyNumero NLP."""
