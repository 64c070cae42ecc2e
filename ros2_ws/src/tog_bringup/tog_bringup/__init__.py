"""Launching and composing the tog graph: the one package that knows every node."""
