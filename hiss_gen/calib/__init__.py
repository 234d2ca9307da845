"""Sim-to-real: real RealSense captures, their IR statistics and matcher behaviour, and the fits
that calibrate a rig's sensor model to them (``hiss-gen calibrate``, ``hiss-gen realism``)."""
