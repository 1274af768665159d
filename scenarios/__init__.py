"""Shots as data, their loader and validator, the benchmark runner and the ``cinema`` CLI."""
