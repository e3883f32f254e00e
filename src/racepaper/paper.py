"""The paper's published numbers (He, Zeng, Sreenath, ICRA 2022), typed once.

Tables I-III and the planner's solve times of Sec. IV, as printed; :mod:`racepaper.tables`
puts them beside ours in every table and the figures draw them.
"""

from __future__ import annotations

import pandas as pd

from .campaign import SPEED_BINS

__all__ = ["PAPER_CASES", "PAPER_TABLE2", "PAPER_TABLE3", "PAPER_SOLVE_MS", "PAPER_TABLE1"]

#: Cases per speed bin (Table II) and per cell (Table III) in the paper.
PAPER_CASES = 100
#: Paper Table II: speed bin [m/s] -> (mean, min, max) overtaking time [s], one opponent.
PAPER_TABLE2: dict[tuple[float, float], tuple[float, float, float]] = {
    (0.0, 0.4): (1.613, 0.8, 3.6),
    (0.4, 0.8): (2.312, 1.2, 5.2),
    (0.8, 1.2): (3.857, 1.8, 21.6),
    (1.2, 1.6): (13.095, 3.5, 36.1),
}
#: Paper Table III: number of opponents -> success rate after one lap per speed bin.
PAPER_TABLE3: dict[int, dict[tuple[float, float], float]] = {
    1: dict(zip(SPEED_BINS, (1.00, 1.00, 0.96, 0.84))),
    2: dict(zip(SPEED_BINS, (1.00, 1.00, 0.98, 0.66))),
    3: dict(zip(SPEED_BINS, (1.00, 0.98, 0.84, 0.36))),
}
#: Paper Sec. IV: mean planner solve time [ms] with 1, 2, 3 surrounding vehicles.
PAPER_SOLVE_MS: dict[int, float] = {1: 39.21, 2: 39.41, 3: 40.23}

_T1_COLS = ("approach", "publication", "reference", "lap_timing", "static_agent",
            "moving_agent", "update_frequency_hz", "planner", "dynamics_accuracy")
# Paper Table I, column by column (its bold face dropped; "N/A" as printed); publication is the
# paper's cite key, reference its first author and year (read off the key).
_T1_ROWS = (
    ("GP", "hewing2018cautious", "Hewing 2018", "Yes", "No", "No", "N/A", "No", "N/A"),
    ("DRL", "fuchs2021super", "Fuchs 2021", "Yes", "No", "No", "N/A", "No", "N/A"),
    ("Graph-Search", "stahl2019multilayer", "Stahl 2019", "Yes", "Yes", "One", "15",
     "Yes", "Yes"),
    ("Game Theory", "liniger2019noncooperative", "Liniger 2019", "Yes", "Yes", "One",
     "30", "Yes", "Yes"),
    ("Game Theory", "wang2021game", "Wang 2021", "No", "Yes", "Multiple", "2", "Yes",
     "No"),
    ("Model-Based", "heilmeier2019minimum", "Heilmeier 2019", "Yes", "No", "No",
     "Offline", "Yes", "Yes"),
    ("Model-Based", "rosolia2017learning", "Rosolia 2017", "Yes", "No", "No", "20",
     "No", "Yes"),
    ("Model-Based", "kabzan2019learning", "Kabzan 2019", "Yes", "No", "No", "20", "No",
     "Yes"),
    ("Model-Based", "kapania2020learning", "Kapania 2020", "Yes", "No", "No",
     "Offline", "No", "Yes"),
    ("Model-Based", "febbo2017moving", "Febbo 2017", "No", "Yes", "Multiple", "<1",
     "Yes", "Yes"),
    ("Model-Based", "brudigam2021gaussian", "Brudigam 2021", "No", "Yes", "One", "10",
     "Yes", "Yes"),
    ("Model-Based", "zeng2021safety", "Zeng 2021", "No", "Yes", "One", "<10", "No",
     "Yes"),
    ("Model-Based", "Ours", "He 2022 (the paper)", "Yes", "Yes",
     "Multiple", ">25", "Yes", "Yes"),
)
#: Paper Table I (literature comparison), one row per publication.
PAPER_TABLE1 = pd.DataFrame(list(_T1_ROWS), columns=list(_T1_COLS))
