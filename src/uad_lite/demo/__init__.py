"""`uad-lite serve`: a local web page and a small JSON API to try a model on your own photos."""
