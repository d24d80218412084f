"""Onboard software for range-only ASV/AUV triangular formation control (MEDUSA class).

Layers (imports only go downwards): pure algorithms -> role cores -> shells -> links.
See README.md, section "Architecture".
"""

__version__ = "0.1.0"
