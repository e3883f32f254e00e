"""What the pipeline makes, declared once: tracks, profiles and campaigns.

The ``Makefile`` (through :func:`make_vars`, printed by ``python3 src/racepaper/registry.py
make``), :func:`racepaper.cases.campaign_cases`, :mod:`racepaper.tables` and the notebooks
read this module; nothing else lists them.  Adding a campaign is one :class:`CampaignSpec` in
:data:`CAMPAIGNS`; adding a track is one layout in :mod:`racepaper.track_layouts` (its name,
its segments), which every stage then picks up (its LMPC data, and the tables if it is listed in
:data:`TABLE_TRACKS`).

Only the standard library is used (the ``Makefile`` reads it before ``.venv`` exists), and the
module is not racing code: a case carries its own seed, index, variant and track into its
cache key (:meth:`racepaper.cases.Case.key`), so editing a count here keeps every cached
case (:data:`racepaper.sources.NOT_RACING`).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

if __package__:                             # as racepaper.registry
    from .track_layouts import PAPER_TRACK, TRACK_NAMES
else:                                       # as a script: python3 src/racepaper/registry.py
    import importlib.util
    from pathlib import Path
    _spec = importlib.util.spec_from_file_location(
        "_racepaper_track_layouts", Path(__file__).resolve().parent / "track_layouts.py")
    _layouts = importlib.util.module_from_spec(_spec)
    _spec.loader.exec_module(_layouts)
    PAPER_TRACK, TRACK_NAMES = _layouts.PAPER_TRACK, _layouts.TRACK_NAMES

__all__ = ["PROFILES", "LMPC_LAPS", "DATA_TRACKS", "PAPER_TRACK", "TABLE_TRACKS",
           "ABLATION_VARIANTS", "CampaignSpec", "CAMPAIGNS", "campaign", "campaign_names",
           "campaign_groups", "make_vars"]

#: Parameter profiles: ``full`` is the paper's experiment (the default of ``make figures``, the
#: committed tables come from it), ``smoke`` a few cases per cell (CI).
PROFILES: tuple[str, ...] = ("full", "smoke")
#: LMPC laps recorded per track by ``make data`` (after the tracking laps), per data profile.
LMPC_LAPS: dict[str, int] = {"full": 15, "smoke": 4}
#: Tracks that get LMPC data: every built-in layout.
DATA_TRACKS: tuple[str, ...] = TRACK_NAMES
#: Tracks of Tables II and III, in table order (the paper's first).
TABLE_TRACKS: tuple[str, ...] = (PAPER_TRACK, "l_shape")
#: Strategy variants raced as ablations on the paper's track, in table order after ``full``
#: (each a :data:`racepaper.strategy.VARIANTS` entry; a test checks that the two agree).
ABLATION_VARIANTS: tuple[str, ...] = (
    "mpc_cbf_only", "single_region", "no_switch_penalty", "paper_range", "paper_barrier",
    "plan_linearization", "centre_bound", "no_follow_margin", "width_corridor",
    "no_separation_heading", "frenet_ds", "fixed_sides", "sqp_max_iter_5",
    "no_keep_pass", "constant_margins", "boundary_reference", "steering_rate_5",
    "narrow_corridors", "no_lookahead", "lane_change_6", "no_ego_rate",
    "bezier_weight_20", "paper")


@dataclass(frozen=True)
class CampaignSpec:
    """One campaign of the pipeline."""

    name: str
    """Its name: the CSV's stem and the ``campaign`` column (``table2``, ``ablation_paper``)."""
    kind: str
    """The cases it races: ``"table2"`` (one opponent 10-30 m ahead, until overtaken),
    ``"table3"`` (1-3 opponents 5-15 m ahead, one lap) or ``"table4"`` (Table III's draw
    raced once per opponent behaviour, :mod:`racepaper.traffic`)."""
    variant: str
    """Strategy variant (:data:`racepaper.strategy.VARIANTS`)."""
    per_cell: tuple[tuple[str, int], ...]
    """Cases per cell (Table III) or per speed bin (Table II), per profile."""
    seed: int
    """Campaign seed (case ``i`` of cell ``c`` draws from ``[seed, c, i]``)."""
    tracks: tuple[str, ...]
    """Tracks it runs on."""
    bins: tuple[tuple[float, float], ...] | None = None
    """Its speed bins [m/s] (None: the paper's four, :data:`racepaper.cases.SPEED_BINS`)."""
    group: str | None = None
    """Campaigns of one group race together on each of their tracks: one papermill run of
    ``04_campaign.ipynb`` and one pool of workers for all of them, each still written to its
    own CSV (the same bytes as raced alone).  The ablations form one: twenty-three small campaigns,
    each of which alone paid 7-8 s for starting papermill, its kernel and its workers.
    None: a run of its own."""
    reference: str | None = None
    """A full-strategy campaign on the same tracks (the ablations: ``table3``) that races
    this one's scenarios too and runs first: a case whose race there witnessed that this
    campaign's variant would have raced it the same, bit for bit, takes that row instead of
    racing (:func:`racepaper.campaign.run_campaign`'s ``reference``).  None: every case
    raced."""

    def cases_per_cell(self, profile: str) -> int:
        """Cases per cell in ``profile``."""
        table = dict(self.per_cell)
        if profile not in table:
            raise ValueError(f"campaign {self.name!r} has no size for profile {profile!r}; "
                             f"it has {', '.join(table)}")
        return table[profile]


def _ablation(variant: str) -> CampaignSpec:
    return CampaignSpec(f"ablation_{variant}", "table3", variant,
                        (("full", 25), ("smoke", 1)), 2023, (PAPER_TRACK,), group="ablations",
                        reference="table3")


#: Every campaign, in the order of the tables (Table II, Table III, the ablations, Table IV).
CAMPAIGNS: tuple[CampaignSpec, ...] = (
    CampaignSpec("table2", "table2", "full", (("full", 100), ("smoke", 2)), 2022, TABLE_TRACKS),
    CampaignSpec("table3", "table3", "full", (("full", 100), ("smoke", 2)), 2023, TABLE_TRACKS),
    *(_ablation(v) for v in ABLATION_VARIANTS),
    # beyond the paper: opponents that react (constant, follow, block) at 0.4-1.2 m/s
    CampaignSpec("table4", "table4", "full", (("full", 50), ("smoke", 1)), 2024,
                 (PAPER_TRACK,), ((0.4, 0.8), (0.8, 1.2))),
)


def campaign(name: str, campaigns=None) -> CampaignSpec:
    """The campaign called ``name`` (a ``ValueError`` listing the known ones otherwise)."""
    campaigns = CAMPAIGNS if campaigns is None else campaigns
    for spec in campaigns:
        if spec.name == name:
            return spec
    raise ValueError(f"unknown campaign {name!r}; known: {', '.join(c.name for c in campaigns)}")


def campaign_names(track: str | None = None, campaigns=None) -> tuple[str, ...]:
    """Names of the campaigns (on ``track`` only, if given), in table order."""
    campaigns = CAMPAIGNS if campaigns is None else campaigns
    return tuple(c.name for c in campaigns if track is None or track in c.tracks)


def campaign_groups(campaigns=None) -> dict[str, tuple[str, ...]]:
    """The groups of :attr:`CampaignSpec.group`: name -> its campaigns, in table order.  A
    group's campaigns run on the same tracks (a ``ValueError`` otherwise), and a group is not
    named like a campaign (its run's notebook and cache folder take its name)."""
    campaigns = CAMPAIGNS if campaigns is None else campaigns
    out: dict[str, list[CampaignSpec]] = {}
    for spec in campaigns:
        if spec.group is not None:
            out.setdefault(spec.group, []).append(spec)
    names = {c.name for c in campaigns}
    for g, specs in out.items():
        if g in names or not g.isidentifier():
            raise ValueError(f"campaign group {g!r} must be an identifier that names no campaign")
        if len({s.tracks for s in specs}) != 1:
            raise ValueError(f"the campaigns of group {g!r} run on different tracks: "
                             + "; ".join(f"{s.name}: {', '.join(s.tracks)}" for s in specs))
    return {g: tuple(s.name for s in specs) for g, specs in out.items()}


def make_vars(campaigns=None) -> list[str]:
    """The ``Makefile``'s variables as one-word ``make`` assignments (``NAME:=value``,
    ``NAME+=value``), read there by ``$(foreach v,...,$(eval $(v)))``: ``CAMPAIGN_RUNS`` (every
    ``<track>/<campaign>``), ``CAMPAIGN_GROUPS`` (every ``<track>/<group>``) with
    ``GROUP_<group>`` (its campaigns), ``CAMPAIGN_REFERENCES`` (every
    ``<track>/<campaign>,<track>/<reference>``, :attr:`CampaignSpec.reference`),
    ``SEED_<campaign>``, ``PER_CELL_<campaign>_<profile>``."""
    campaigns = CAMPAIGNS if campaigns is None else campaigns
    groups = campaign_groups(campaigns)
    out = ["PROFILES:=", *(f"PROFILES+={p}" for p in PROFILES),
           "TRACKS:=", *(f"TRACKS+={t}" for t in DATA_TRACKS),
           f"PAPER_TRACK:={PAPER_TRACK}",
           "TABLE_TRACKS:=", *(f"TABLE_TRACKS+={t}" for t in TABLE_TRACKS),
           *(f"N_LMPC_LAPS_{p}:={n}" for p, n in LMPC_LAPS.items()),
           "CAMPAIGN_RUNS:="]
    for spec in campaigns:
        for tr in spec.tracks:
            out.append(f"CAMPAIGN_RUNS+={tr}/{spec.name}")
    out.append("CAMPAIGN_GROUPS:=")
    for g, names in groups.items():
        for tr in campaign(names[0], campaigns).tracks:
            out.append(f"CAMPAIGN_GROUPS+={tr}/{g}")
        out += [f"GROUP_{g}:=", *(f"GROUP_{g}+={n}" for n in names)]
    out.append("CAMPAIGN_REFERENCES:=")
    for spec in campaigns:
        if spec.reference is not None:
            ref = campaign(spec.reference, campaigns)
            if ref.variant != "full" or not set(spec.tracks) <= set(ref.tracks):
                raise ValueError(f"campaign {spec.name!r}: its reference {ref.name!r} must be a "
                                 "full-strategy campaign on its tracks")
            out += [f"CAMPAIGN_REFERENCES+={tr}/{spec.name},{tr}/{ref.name}"
                    for tr in spec.tracks]
    for spec in campaigns:
        out.append(f"SEED_{spec.name}:={spec.seed}")
        for profile in PROFILES:
            out.append(f"PER_CELL_{spec.name}_{profile}:={spec.cases_per_cell(profile)}")
    for word in out:
        if any(ch.isspace() for ch in word) or "$" in word:
            raise ValueError(f"registry value {word!r} is not one make word")
    return out


def main(argv: list[str]) -> int:
    if argv != ["make"]:
        print("usage: python3 registry.py make", file=sys.stderr)
        return 2
    print("\n".join(make_vars()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
