"""Offscreen rendering (``offscreen``: moderngl on EGL, ``fallback``: matplotlib), camera
framing (``camera``), video writing (``video``) and the ``render``/``animate`` commands (``cli``)."""
