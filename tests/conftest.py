"""Shared pytest configuration."""
import os

# Mitsuba's fast variant needs libLLVM >= 16; the project finds it itself, this only keeps
# drjit's kernel cache inside the test run's home.
os.environ.setdefault("HISS_GEN_CACHE", os.path.join(os.path.expanduser("~"), ".cache", "hiss_gen"))
