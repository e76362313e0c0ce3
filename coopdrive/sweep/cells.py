"""The cells of a sweep: one (scenario, ego, RSU policy, condition) each, as scenario overrides.

A cell is what one ``coopdrive eval`` row would run: every condition is a set of
``--set`` strings on the scenario, so a cell's episodes can be rerun by hand with the
overrides its report lists. Conditions:

- ``budget``: the byte budget [B/s] of every RSU's SDSM link. The scenario's default
  link keeps serving the egos' BSMs, so a tight RSU budget never silences them. With
  ``scope="shared"`` the budget is the junction's total: each of the N RSUs gets B/N
  (an even, static split, as a coordinated deployment would provision it);
- robustness axes (:data:`AXES`): the ego's GNSS at the OmniV2X paper's levels, the
  channel's latency, independent and Gilbert-Elliott burst loss, the RSU detector's
  object dropout and box-centre error.

The RSU policy ``rsu-none`` sends nothing, whatever the budget: a budget sweep runs it
once, as the reference at 0 B/s.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from typing import Callable

from coopdrive.scenario import ScenarioConfig, load_scenario
from coopdrive.sensors.config import GnssConfig

SILENT_RSU = "rsu-none"  # the policy that sends nothing: one cell, whatever the budget
BUDGET_SCOPES = ("per-rsu", "shared")


@dataclass(frozen=True)
class Cell:
    """One condition of one (scenario, ego, RSU policy)."""

    scenario: str
    ego: str
    rsu: str
    axis: str  # "budget" or one of AXES
    value: float  # the condition's level in the axis's unit (budget: B/s per the scope; 0 for rsu-none)
    overrides: tuple[str, ...] = ()  # scenario --set strings that make the condition
    ego_overrides: tuple[str, ...] = ()

    @property
    def key(self) -> str:
        """A file-safe id, readable and unique: what the records of the cell are filed under."""
        digest = hashlib.sha256(json.dumps(dataclasses.asdict(self), sort_keys=True).encode()).hexdigest()[:10]
        return f"{self.scenario}__{self.ego}__{self.rsu}__{self.axis}-{self.value:g}__{digest}"

    @property
    def label(self) -> str:
        return f"{self.axis} {self.value:g}"


def toml_value(value) -> str:
    """``value`` (from ``dataclasses.asdict`` of a config) as a TOML inline value, the
    text an override's right-hand side takes."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        if isinstance(value, float) and math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string: JSON's escapes are TOML's
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {type(value).__name__} {value!r}")


def budget_overrides(sc: ScenarioConfig, budget: float, scope: str = "per-rsu") -> tuple[str, ...]:
    """The override that gives each RSU of ``sc`` an SDSM link budget of ``budget`` B/s
    (``per-rsu``) or ``budget / N`` (``shared`` among its N RSUs); every other setting of
    the link is the scenario's default link."""
    if scope not in BUDGET_SCOPES:
        raise ValueError(f"budget scope {scope!r}; expected one of {', '.join(BUDGET_SCOPES)}")
    if not budget > 0:
        raise ValueError(f"budget {budget!r} B/s; expected > 0")
    names = sc.rsu_names
    if not names:
        raise ValueError("the scenario has no RSU: a budget sweep needs one")
    each = budget / len(names) if scope == "shared" else budget
    link = dataclasses.replace(sc.channel.default, budget_bytes_per_s=float(each))
    kept = [dataclasses.asdict(p) for p in sc.channel.per_sender if p.sender not in names]
    items = kept + [{"sender": n, "link": dataclasses.asdict(link)} for n in names]
    return (f"channel.per_sender={toml_value(items)}",)


# ----------------------------------------------------------------------------- robustness axes
def _gnss(sc: ScenarioConfig, level: float) -> tuple[str, ...]:
    if level != int(level):
        raise ValueError(f"gnss level {level!r}; expected an integer 0..5 (GnssConfig.paper_level)")
    g = GnssConfig.paper_level(int(level))
    return (f"gnss.position_sigma_m={g.position_sigma_m!r}", f"gnss.heading_sigma_rad={g.heading_sigma_rad!r}")


def _latency(sc: ScenarioConfig, latency_s: float) -> tuple[str, ...]:
    return (f"channel.default.latency_s={latency_s!r}",)


def _loss(sc: ScenarioConfig, p: float) -> tuple[str, ...]:
    return ("channel.default.loss=independent", f"channel.default.loss_prob={p!r}")


def _burst_loss(sc: ScenarioConfig, p: float) -> tuple[str, ...]:
    """Gilbert-Elliott with mean loss ``p``: the scenario's bad-state loss and burst length
    kept, the good-to-bad rate solved for ``p`` (lossless good state)."""
    ge = sc.channel.default.gilbert_elliott
    if not 0 <= p < ge.loss_bad:
        raise ValueError(f"burst loss {p!r}; expected 0 <= p < {ge.loss_bad} (the bad state's loss)")
    pi_bad = p / ge.loss_bad
    p_gb = pi_bad * ge.p_bad_to_good / (1.0 - pi_bad)
    return ("channel.default.loss=gilbert_elliott", "channel.default.gilbert_elliott.loss_good=0.0",
            f"channel.default.gilbert_elliott.p_good_to_bad={min(p_gb, 1.0)!r}")


def _dropout(sc: ScenarioConfig, d: float) -> tuple[str, ...]:
    return tuple(f"rsus.{k}.detect_prob_max={r.degraded(dropout=d, position_error_m=0).detect_prob_max!r}"
                 for k, r in enumerate(sc.rsus))


def _detection_error(sc: ScenarioConfig, e: float) -> tuple[str, ...]:
    return tuple(s for k, r in enumerate(sc.rsus)
                 for s in (f"rsus.{k}.position_sigma_long_m={e!r}", f"rsus.{k}.position_sigma_lat_m={e!r}"))


@dataclass(frozen=True)
class Axis:
    name: str
    unit: str
    levels: tuple[float, ...]  # the default levels of `coopdrive sweep robustness`
    overrides: Callable[[ScenarioConfig, float], tuple[str, ...]]
    replay: str | None  # the ReplayOptions field that replays it open loop (None: closed loop only)
    doc: str


AXES = {a.name: a for a in (
    Axis("gnss_level", "level", (0, 1, 2, 3, 4, 5), _gnss, "localisation_noise",
         "ego GNSS white noise at the OmniV2X paper's levels 0..5 (0.1 m / 0.01 rad .. 5 m / 0.5 rad)"),
    Axis("latency_s", "s", (0.0, 0.1, 0.2, 0.5), _latency, "latency_s", "fixed V2X delivery latency"),
    Axis("loss", "1", (0.0, 0.1, 0.3, 0.5), _loss, None, "independent message loss per receiver"),
    Axis("burst_loss", "1", (0.1, 0.3, 0.5), _burst_loss, None,
         "Gilbert-Elliott burst loss with this mean (the scenario's burst length and bad-state loss)"),
    Axis("dropout", "1", (0.0, 0.1, 0.3), _dropout, "object_dropout",
         "RSU detector object dropout (scales its detection probability)"),
    Axis("detection_error_m", "m", (0.0, 0.25, 0.5), _detection_error, "detection_noise_m",
         "RSU box-centre error, 1 sigma along and across the heading (0: exact centres)"),
)}


def parse_axes(text: str) -> dict[str, tuple[float, ...]]:
    """``gnss_level,latency_s=0:0.3`` -> each named axis with its levels (default levels
    where none are given; levels separated by ``:``). ``all`` = every axis."""
    out: dict[str, tuple[float, ...]] = {}
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        name, _, levels = item.partition("=")
        names = list(AXES) if name == "all" else [name]
        for n in names:
            if n not in AXES:
                raise ValueError(f"unknown robustness axis {n!r}; expected one of {', '.join(AXES)} or all")
            try:
                out[n] = tuple(float(v) for v in levels.split(":")) if levels else AXES[n].levels
            except ValueError:
                raise ValueError(f"axis {n}: levels {levels!r} must be numbers separated by ':'") from None
    if not out:
        raise ValueError(f"no robustness axis in {text!r}; expected e.g. gnss_level,loss=0:0.3")
    return out


def budget_cells(scenarios, ego: str, rsus, budgets, scope: str = "per-rsu",
                 ego_overrides: tuple[str, ...] = (), base: tuple[str, ...] = ()) -> list[Cell]:
    """Every (scenario, RSU policy, budget); ``rsu-none`` once per scenario. ``base``:
    overrides applied to every cell before the budget."""
    cells = []
    for name in scenarios:
        sc = load_scenario(name, base)
        for rsu in rsus:
            if rsu == SILENT_RSU:
                cells.append(Cell(name, ego, rsu, "budget", 0.0, tuple(base), tuple(ego_overrides)))
                continue
            for b in budgets:
                cells.append(Cell(name, ego, rsu, "budget", float(b), (*base, *budget_overrides(sc, b, scope)),
                                  tuple(ego_overrides)))
    return cells


def robustness_cells(scenarios, ego: str, rsus, axes: dict[str, tuple[float, ...]],
                     ego_overrides: tuple[str, ...] = (), base: tuple[str, ...] = ()) -> list[Cell]:
    """Every (scenario, RSU policy, axis, level)."""
    cells = []
    for name in scenarios:
        sc = load_scenario(name, base)
        for rsu in rsus:
            for axis, levels in axes.items():
                for v in levels:
                    cells.append(Cell(name, ego, rsu, axis, float(v), (*base, *AXES[axis].overrides(sc, float(v))),
                                      tuple(ego_overrides)))
    return cells
