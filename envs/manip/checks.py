"""Config-field validation shared by the table-top dataclasses: errors name the field and its allowed values."""

import numpy as np


def int_in(owner: str, field: str, value, lo: int, hi: int) -> None:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
        raise ValueError(f"{owner}.{field} must be an int in {lo}..{hi}, got {value!r}")


def number_in(owner: str, field: str, value, lo: float, hi: float, unit: str = "") -> None:
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
    if not ok or not lo <= value <= hi:
        raise ValueError(f"{owner}.{field} must be a number in [{lo}, {hi}]{unit}, got {value!r}")
