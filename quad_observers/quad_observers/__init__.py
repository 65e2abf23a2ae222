"""State observers on a plain-Python interface (SMO, truth oracle, ...) and the generic observer node that hosts any of them."""
