"""Onboard software for range-only ASV/AUV triangular formation control (MEDUSA class).

Layers (imports only go downwards): pure algorithms -> role cores -> shells -> links.
See docs/architecture.md.
"""

__version__ = "0.1.0"
