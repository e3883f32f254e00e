"""racepaper: autonomous racing with multiple vehicles (He, Zeng, Sreenath, ICRA 2022)."""

__version__ = "0.1.0"
