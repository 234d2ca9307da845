"""d3roma: the D3RoMa disparity-diffusion trainer, sampler and evaluator (CoRL 2024).

Importing this package is cheap; torch / diffusers / accelerate are imported by the modules that
need them (``d3roma.model``, ``d3roma.diffusion``, ``d3roma.train`` ...).

Conventions shared by every module (see ``d3roma.data`` for the sample dict):

* Disparity is in pixels of the left IR image, ``d = fx * b / z``; 0 marks "no value".
* Network inputs and outputs live in [-1, 1]: IR / colour images as ``x / 127.5 - 1``, disparity
  through :mod:`d3roma.normalize` (GT and raw disparity with the same mapping).
* Tensors are ``(B, C, H, W)`` float32; masks are bool.
"""

__version__ = "0.1.0"
