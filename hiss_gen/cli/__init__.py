"""Thin command-line entry points: parse, validate, call the stage's main function."""
