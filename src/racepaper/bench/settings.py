"""Profiles, repetition counts and shared constants of the benchmarks."""

from __future__ import annotations

from pathlib import Path

__all__ = ["PROFILES", "REPS", "EXTRAS", "DATA_DIR", "reps"]

#: Accepted values of ``--profile``.
PROFILES: tuple[str, ...] = ("full", "smoke")

#: Repetition counts per benchmark and profile: ``REPS[name][profile] -> dict``.
REPS: dict[str, dict[str, dict[str, int]]] = {
    # `calls` timed Simulator.step calls after `warmup` untimed ones.
    "sim_period_ms": {"full": {"warmup": 200, "calls": 2000},
                      "smoke": {"warmup": 20, "calls": 200}},
    # `laps` closed-loop MPC laps on l_shape; the first `warmup` solves are not counted.
    "mpc_tracking_ms": {"full": {"warmup": 10, "laps": 3},
                        "smoke": {"warmup": 5, "laps": 1}},
    # `laps` LMPC laps after the two tracking laps on l_shape; every LMPC solve is timed.
    "lmpc_ms": {"full": {"warmup": 5, "laps": 4}, "smoke": {"warmup": 5, "laps": 1}},
    # the safety set: `per_count` seeded scenarios for each of 1, 2, 3 opponents on l_shape;
    # its overtaking steps are replayed by the planner benchmarks
    "safety_set": {"full": {"per_count": 10}, "smoke": {"per_count": 2}},
    # the cluster set: `per_count` seeded races with three opponents starting 5-8 m ahead
    # (scenario seed `seed`); its planner steps are replayed too
    "cluster_set": {"full": {"per_count": 10, "seed": 2023},
                    "smoke": {"per_count": 2, "seed": 2023}},
    # planner steps with each problem rebuilt and solved by IPOPT: the first `steps` of
    # the recorded 3-opponent steps (every one is also timed the built-once way)
    "planner_ms_n3_rebuild_ipopt": {"full": {"steps": 30}, "smoke": {"steps": 3}},
    # the planner benchmarks replay the recorded steps `repeat` times, interleaving the steps
    # with 1, 2 and 3 opponents in range (reset before each)
    "planner_replay": {"full": {"repeat": 5}, "smoke": {"repeat": 1}},
    # the first `per_cell` Table III cases of each of the 12 cells on the paper's track, of
    # which the first `cases` (in the campaign's order) are timed
    "campaign_case_s": {"full": {"per_cell": 3, "cases": 36},
                        "smoke": {"per_cell": 1, "cases": 3}},
}

#: Results of the benchmarks that are not timings (the safety set's outcome), by name.
EXTRAS: dict[str, dict] = {}

_SEED = 0
_TRACK = "l_shape"
_V_TARGET = 0.8
#: The repository's offline data (``make data``), which the race benchmarks use.
DATA_DIR = Path(__file__).resolve().parents[3] / "data"


def reps(name: str, profile: str) -> dict[str, int]:
    """Repetition counts of benchmark ``name`` under ``profile`` (see :data:`REPS`)."""
    if profile not in PROFILES:
        raise ValueError(f"profile {profile!r}: expected one of {PROFILES}")
    return REPS[name][profile]
