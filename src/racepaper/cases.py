"""The cases of the Monte Carlo campaigns (the paper's Sec. IV), drawn reproducibly.

:func:`table2_cases` (one opponent 10-30 m ahead, 100 per speed bin; the output is
the overtaking time) and :func:`table3_cases` (1, 2 or 3 opponents 5-15 m ahead, 100 per
speed bin and count; the output is the success rate after one lap), on any track (the paper's,
:data:`racepaper.track.PAPER_TRACK`, by default).  Opponents drive at a constant speed,
uniform in the bin, along a constant ``e_y`` uniform in ``[-0.7, 0.7]`` m; a draw is redrawn
until it is physically possible (:func:`racepaper.experiments.sample_scenario`: no two cars'
rectangles overlap at the start or at any step up to 1.5 x the track's minimum lap time,
driving as drawn; none starting, after wrapping around the lap, less than 5 m ahead of or 1 m
behind the ego, which starts at racing speed), and the case records how many draws were
rejected (``redraws``).  Case ``i`` of cell ``c`` draws its scenario from
``numpy.random.default_rng([campaign_seed, c, i])`` and races with the noise of the seed
derived from them, so its result depends on nothing else -- not on the worker that ran it, nor
on the order -- and the first ``k`` cases of each cell are the same whatever the number per
cell.  The definitions of an overtake's start and end and of success are those of
:mod:`racepaper.passing`; every case row also holds what the unobstructed ego on the
minimum-lap-time lap achieves on the same opponents (``bound_success``,
``bound_overtake_time_<i>``: the physical bound).

The campaigns run them (:func:`racepaper.campaign.run_campaign`).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from .experiments import Scenario, sample_scenario
from .params import HORIZON_LAPS
from .sim import Opponent
from .track import PAPER_TRACK

__all__ = ["SPEED_BINS", "TABLE4_BINS", "Case", "table2_cases", "table3_cases", "table4_cases",
           "campaign_cases"]

#: The paper's speed bins [m/s] (the last one closed).
SPEED_BINS: tuple[tuple[float, float], ...] = ((0.0, 0.4), (0.4, 0.8), (0.8, 1.2), (1.2, 1.6))

@dataclass(frozen=True)
class Case:
    """One race of a campaign."""

    campaign: str
    """Campaign name (``table2``, ``table3``, ``ablation_<variant>``...)."""
    index: int
    """Index of the case in its campaign."""
    seed: int
    """The case's own seed (scenario draw and noise), from the campaign seed and the index."""
    n_opponents: int
    """Number of opponents."""
    speed_bin: tuple[float, float]
    """The opponents' speed bin [m/s]."""
    opponents: tuple[tuple[float, float, float], ...]
    """``(s0, e_y, v_x)`` per opponent (``s0`` relative to the ego's start at the origin)."""
    stop: str = "lap"
    """``"lap"``: one lap (Table III); ``"overtake"``: until every opponent is overtaken."""
    t_max: float = 60.0
    """Time limit of the race [s]."""
    variant: str = "full"
    """Strategy variant (:data:`racepaper.strategy.VARIANTS`)."""
    track: str = "m_shape_icra2022"
    """Track name."""
    redraws: int = 0
    """Draws rejected before this one (:func:`racepaper.experiments.sample_scenario`)."""
    behaviour: str | None = None
    """The opponents' behaviour in a Table IV case (:data:`racepaper.traffic.BEHAVIOURS`:
    raced by :func:`racepaper.traffic.race_traffic`, every contact with its fault); None: the
    paper's opponents, raced by :func:`racepaper.experiments.run_scenario`."""

    def scenario(self) -> Scenario:
        """The :class:`racepaper.experiments.Scenario` of this case."""
        return Scenario(seed=self.seed, opponents=tuple(Opponent(*o) for o in self.opponents),
                        label=f"{self.campaign}:{self.index}", redraws=self.redraws)

    def key(self, fingerprint: str) -> str:
        """Cache key: this case and the code/data fingerprint."""
        blob = json.dumps([asdict(self), fingerprint], sort_keys=True, default=float)
        return hashlib.sha256(blob.encode()).hexdigest()[:32]


def _check_bins(bins):
    bins = tuple((float(a), float(b)) for a, b in bins)
    if not bins:
        raise ValueError("at least one speed bin is needed")
    for a, b in bins:
        if not (math.isfinite(a) and math.isfinite(b)):
            raise ValueError(f"speed bin ({a}, {b}) is not finite")
        if a < 0 or b < 0:
            raise ValueError(f"speed bin ({a}, {b}) is negative: speeds are >= 0 m/s")
        if not a < b:
            raise ValueError(f"speed bin ({a}, {b}) is inverted or empty: need low < high")
    return bins


def _check_count(name, n):
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or int(n) < 0:
        raise ValueError(f"{name} must be a non-negative integer, got {n!r}")
    return int(n)


def _check_track(track):
    from .track import TRACK_NAMES
    if track not in TRACK_NAMES:
        raise ValueError(f"unknown track {track!r}; expected one of {', '.join(TRACK_NAMES)}")
    return track




def _cases(campaign, seed, cells, per_cell, start, stop, t_max, variant, track, data_dir,
           ey=(-0.7, 0.7)):
    from .strategy import VARIANTS
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; expected one of {', '.join(VARIANTS)}")
    from .experiments import flying_start
    from .offline import load_offline
    from .params import VehicleParams
    from .track import Track
    lo, hi = float(start[0]), float(start[1])
    if not (0 <= lo <= hi):
        raise ValueError(f"start range {start} must satisfy 0 <= low <= high [m]")
    tr = Track.from_name(track)
    data = load_offline(data_dir, track, require_ocp=True)   # names `make data` if missing
    horizon = HORIZON_LAPS * data.min_lap_time
    x0 = flying_start(data)
    X0, Y0, psi0 = tr.to_global(0.0, float(x0[5]))
    ego_pose = (X0, Y0, psi0 + float(x0[3]))
    veh = VehicleParams()
    out = []
    idx = 0
    for cell, (n, b) in enumerate(cells):
        for i in range(per_cell):
            # (seed, cell, i): the first k cases of a cell are the same for any per_cell, so an
            # ablation with fewer cases per cell races the first Table III scenarios of each
            cs = int(np.random.SeedSequence([int(seed), cell, i]).generate_state(1)[0])
            sc = sample_scenario(np.random.default_rng([int(seed), cell, i]), n, tr, horizon,
                                 speed=b, start=(lo, hi), ey=ey, length=veh.length,
                                 width=veh.width, seed=cs, ego_pose=ego_pose)
            out.append(Case(campaign, idx, cs, n, b,
                            tuple((o.s0, o.ey, o.vx) for o in sc.opponents), stop, float(t_max),
                            variant, track, sc.redraws))
            idx += 1
    return out


def table2_cases(n_per_bin: int = 100, seed: int = 2022, bins=SPEED_BINS, start=(10.0, 30.0),
                 track: str = PAPER_TRACK, variant: str = "full", t_max: float = 90.0, *,
                 data_dir) -> list[Case]:
    """Table II: one opponent ``U(start)`` m ahead, ``n_per_bin`` cases per speed bin.

    ``data_dir`` holds the track's LMPC data and its minimum-lap-time lap (``make data``):
    the scenarios are drawn physically possible over 1.5 of that lap time
    (:data:`racepaper.params.HORIZON_LAPS`), with the ego at its flying start.
    """
    n = _check_count("n_per_bin", n_per_bin)
    bins = _check_bins(bins)
    return _cases("table2" if variant == "full" else f"table2_{variant}", seed,
                  [(1, b) for b in bins], n, start, "overtake", t_max, variant,
                  _check_track(track), data_dir)


def table3_cases(n_per_cell: int = 100, seed: int = 2023, counts=(1, 2, 3), bins=SPEED_BINS,
                 start=(5.0, 15.0), track: str = PAPER_TRACK, variant: str = "full",
                 t_max: float = 60.0, *, data_dir) -> list[Case]:
    """Table III: 1, 2 or 3 opponents ``U(start)`` m ahead, ``n_per_cell`` cases per cell.

    ``data_dir`` as in :func:`table2_cases`.
    """
    n = _check_count("n_per_cell", n_per_cell)
    bins = _check_bins(bins)
    counts = tuple(_check_count("opponent count", c) for c in counts)
    if any(c < 1 for c in counts):
        raise ValueError(f"opponent counts {counts} must be >= 1")
    return _cases("table3" if variant == "full" else f"ablation_{variant}", seed,
                  [(c, b) for c in counts for b in bins], n, start, "lap", t_max, variant,
                  _check_track(track), data_dir)


#: Table IV's speed bins [m/s]: the two middle bins of the paper's.
TABLE4_BINS: tuple[tuple[float, float], ...] = SPEED_BINS[1:3]


def table4_cases(n_per_cell: int = 50, seed: int = 2024, behaviours=None, counts=(1, 2, 3),
                 bins=TABLE4_BINS, start=(5.0, 15.0), track: str = PAPER_TRACK,
                 variant: str = "full", t_max: float = 60.0, *, data_dir) -> list[Case]:
    """Table IV (beyond the paper): the opponents' behaviour x 1-3 opponents ``U(start)`` m
    ahead x speed bin, one lap, ``n_per_cell`` cases per cell.  Every behaviour races the
    same scenarios (a paired comparison): the Table III draw of ``seed``, then each case once
    per behaviour of ``behaviours`` (default :data:`racepaper.traffic.BEHAVIOURS`)."""
    from .traffic import BEHAVIOURS
    behaviours = tuple(BEHAVIOURS if behaviours is None else behaviours)
    unknown = [b for b in behaviours if b not in BEHAVIOURS]
    if unknown or not behaviours:
        raise ValueError(f"behaviours {behaviours!r}: expected some of {', '.join(BEHAVIOURS)}")
    base = table3_cases(n_per_cell, seed, counts=counts, bins=bins, start=start, track=track,
                        variant=variant, t_max=t_max, data_dir=data_dir)
    name = "table4" if variant == "full" else f"table4_{variant}"
    return [replace(c, campaign=name, index=j * len(base) + c.index, behaviour=b)
            for j, b in enumerate(behaviours) for c in base]


def campaign_cases(name: str, per_cell: int, seed: int | None = None,
                   track: str = PAPER_TRACK, *, data_dir, bins=None,
                   campaigns=None) -> list[Case]:
    """The cases of a campaign of the registry (:data:`racepaper.registry.CAMPAIGNS`, or
    ``campaigns``): its kind's cases (:func:`table2_cases` or :func:`table3_cases`) with its
    strategy variant, ``per_cell`` per cell, on ``track`` (one of the campaign's tracks).

    ``seed`` defaults to the campaign's, ``bins`` to its speed bins
    (:attr:`racepaper.registry.CampaignSpec.bins`).  An ablation races the Table III scenarios
    (same seed, hence the same opponents) with another strategy variant.
    """
    from .registry import campaign
    spec = campaign(name, campaigns)
    _check_track(track)
    if track not in spec.tracks:
        raise ValueError(f"campaign {name!r} runs on {', '.join(spec.tracks)}, not on {track!r}")
    seed = spec.seed if seed is None else seed
    make = {"table2": table2_cases, "table3": table3_cases,
            "table4": table4_cases}.get(spec.kind)
    if make is None:
        raise ValueError(f"campaign {name!r}: unknown kind {spec.kind!r} "
                         "(table2, table3 or table4)")
    if bins is None:
        bins = spec.bins if spec.bins is not None else SPEED_BINS
    return make(per_cell, seed, bins=bins, track=track, data_dir=data_dir, variant=spec.variant)
