"""The demo's GIF: one seed, the ego without V2X (left) and with V2X (right), side by side.

Episodes are deterministic by seed, so the GIF re-simulates, with rendering, the episode
that :func:`choose_episode` picks from the demo's per-episode records, and
:func:`render_episode` hands back that run's record for the caller to check against the
table's. Each frame (:func:`compose_frame`) shows both top-down views
(:mod:`coopdrive.sim.render`, through ``env.render()``) under a title each, the clock, the
bytes the RSU has sent and the ego has received so far, the outcome once it happens, and a
legend in the renderer's colours. The side whose episode ends first holds its last frame.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from coopdrive.environment.parallel import CoopDriveEnv
from coopdrive.eval import run_episode, write_gif
from coopdrive.policies.team import PolicyTeam
from coopdrive.sim import render as colours

PANEL_PX = 420  # [px] side of each top-down view in the GIF (the renderer draws 600 px; 120 m -> 3.5 px/m)
MARGIN_PX = 6  # [px] padding around the texts
LINE_PX = 16  # [px] height of one line of text
BACKGROUND = (24, 24, 28)
TEXT = (235, 235, 235)
OUTCOME_COLOURS = {"COLLISION": (200, 30, 30), "OFF ROAD": (200, 110, 20), "ARRIVED": (30, 150, 60),
                   "TIME UP": (90, 90, 100)}
# (label, how the renderer draws it): the legend, in the colours of coopdrive.sim.render
LEGEND = (
    ("ego", "box", colours.EGO),
    ("car", "box", colours.CAR),
    ("truck", "box", colours.TRUCK),
    ("pedestrian", "box", colours.PEDESTRIAN),
    ("cyclist", "box", colours.CYCLIST),
    ("RSU and its field of view", "dot", (255, 230, 80)),
    ("seen by the ego's camera", "seen", colours.SEEN),
    ("hidden from the ego (no green outline)", "box", colours.CAR),
    ("RSU track", "outline", colours.TRACK),
    ("V2X message delivered to the ego", "line", colours.MESSAGE),
)
LEGEND_COLUMNS = 3
# the metrics that can tell two runs of one seed apart, in the order the chooser tries them
COMPARED = ("collision", "min_ttc_s", "route_completion", "time_s")


@dataclass(frozen=True)
class PanelState:
    """One side of a GIF frame: the top-down view and what the captions say."""

    image: np.ndarray  # (PANEL_PX, PANEL_PX, 3) uint8 top-down view
    time_s: float  # [s] episode clock
    rsu_sent_b: int  # [B] SDSM + MAP bytes every RSU has put on the air so far
    ego_received_b: int  # [B] bytes the ego has received so far
    outcome: str | None  # "COLLISION", "OFF ROAD", "ARRIVED", "TIME UP" once the episode has one


def choose_episode(left: Sequence[dict], right: Sequence[dict]) -> tuple[int, str, bool]:
    """(seed, reason, outcomes differ) of the episode to draw from two runs on the same seeds.

    ``left`` is the run without V2X, ``right`` the one with it (per-episode records from
    :func:`coopdrive.eval.evaluate`). Preference, first match wins, ties to the lowest seed:
    left collides and right does not (then the largest min-TTC gain); right keeps the larger
    min TTC (the largest gain); right completes more of its route (the largest gain); any
    other difference in collision, min TTC, route completion or episode time; else no seed
    differs and the first seed is drawn.
    """
    by_seed = {r["seed"]: r for r in right}
    pairs = [(a["seed"], a, by_seed[a["seed"]]) for a in left if a["seed"] in by_seed]
    if not pairs:
        raise ValueError("choose_episode: the two runs share no seed")
    pairs.sort(key=lambda p: p[0])

    def best(candidates: list, gain) -> tuple[int, dict, dict]:
        return max(candidates, key=lambda p: (gain(p[1], p[2]), -p[0]))

    def ttc_gain(a: dict, b: dict) -> float:
        return b["min_ttc_s"] - a["min_ttc_s"]

    def completion_gain(a: dict, b: dict) -> float:
        return b["route_completion"] - a["route_completion"]

    crash = [p for p in pairs if p[1]["collision"] and not p[2]["collision"]]
    if crash:
        s, a, b = best(crash, ttc_gain)
        return s, f"seed {s}: without V2X the ego collides, with V2X it does not", True
    safer = [p for p in pairs if ttc_gain(p[1], p[2]) > 0]
    if safer:
        s, a, b = best(safer, ttc_gain)
        return s, (f"seed {s}: no collision difference; with V2X the ego keeps a min TTC of {b['min_ttc_s']:.2f} s "
                   f"against {a['min_ttc_s']:.2f} s without (the largest gain)"), True
    further = [p for p in pairs if completion_gain(p[1], p[2]) > 0]
    if further:
        s, a, b = best(further, completion_gain)
        return s, (f"seed {s}: no collision or min-TTC gain; with V2X the ego completes {b['route_completion']:.2f} "
                   f"of its route against {a['route_completion']:.2f} without (the largest gain)"), True
    other = [p for p in pairs if any(p[1][k] != p[2][k] for k in COMPARED)]
    if other:
        s, a, b = other[0]
        keys = ", ".join(k for k in COMPARED if a[k] != b[k])
        return s, f"seed {s}: V2X does not come out ahead on any seed; this one differs in {keys}", True
    s = pairs[0][0]
    return s, f"no episode differs between the two runs (collision, min TTC, route completion, time); seed {s} drawn", False


def _outcome(env: CoopDriveEnv) -> str | None:
    """The first ego's outcome so far, or "TIME UP" once its episode ended without one."""
    status = env.world.ego_status(0)
    if status.crashed:
        return "COLLISION"
    if status.off_road:
        return "OFF ROAD"
    if status.arrived:
        return "ARRIVED"
    return None if env.agents else "TIME UP"


def render_episode(scenario: str, ego: str, rsu: str, seed: int, overrides: Sequence[str] = ()
                   ) -> tuple[dict, list[PanelState]]:
    """Re-simulate one seeded episode with rendering: its record (as in
    :func:`coopdrive.eval.evaluate`) and one :class:`PanelState` per 0.5 s step, the reset included."""
    env = CoopDriveEnv(scenario, overrides=tuple(overrides), render_mode="rgb_array")
    team = PolicyTeam(env, ego, rsu)
    states: list[PanelState] = []

    def on_step(e: CoopDriveEnv, _obs: dict) -> None:
        view = Image.fromarray(e.render()).resize((PANEL_PX, PANEL_PX), Image.Resampling.BOX)
        sent = sum(e.channel.bytes_sent(n) + e.channel.bytes_sent(f"{n}:map") for n in e.rsu_names)
        states.append(PanelState(np.asarray(view), float(e.world.time_s), int(sent),
                                 int(e.channel.bytes_received(e.ego_names[0])), _outcome(e)))

    record = run_episode(team, seed, on_step=on_step)
    return record, states


def _font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    """Pillow's default font; at ``size`` px where Pillow can scale it (>= 10.1)."""
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow 10.0: one fixed-size bitmap font
        return ImageFont.load_default()


def _legend_height() -> int:
    return MARGIN_PX * 2 + LINE_PX * -(-len(LEGEND) // LEGEND_COLUMNS)


def _draw_legend(draw: ImageDraw.ImageDraw, top: int, width: int, font) -> None:
    """The legend in LEGEND_COLUMNS columns, each swatch drawn the way the renderer draws it."""
    column = width // LEGEND_COLUMNS
    for k, (label, kind, colour) in enumerate(LEGEND):
        x = MARGIN_PX + column * (k % LEGEND_COLUMNS)
        y = top + MARGIN_PX + LINE_PX * (k // LEGEND_COLUMNS)
        box = (x, y + 3, x + 16, y + 12)
        if kind == "box":
            draw.rectangle(box, fill=colour)
        elif kind == "seen":  # a road user with the renderer's 2 px "seen" outline
            draw.rectangle(box, fill=colours.CAR, outline=colour, width=2)
        elif kind == "outline":
            draw.rectangle(box, outline=colour, width=1)
        elif kind == "dot":
            draw.ellipse((x + 4, y + 3, x + 12, y + 11), fill=colour, outline=(0, 0, 0))
        else:
            draw.line((x, y + 8, x + 16, y + 8), fill=colour, width=1)
        draw.text((x + 22, y + 1), label, fill=TEXT, font=font)


def compose_frame(left: PanelState, right: PanelState, titles: tuple[str, str], header: str = "") -> np.ndarray:
    """(H, W, 3) uint8 GIF frame: both views side by side, a title, the bytes so far and the
    outcome on each, the clock (the later of the two sides' clocks) and ``header`` on top,
    the legend below."""
    font, big = _font(13), _font(18)
    panel_h, panel_w = left.image.shape[:2]
    width = 2 * panel_w + MARGIN_PX
    header_h = LINE_PX + 2 * MARGIN_PX
    title_h = LINE_PX + MARGIN_PX
    caption_h = LINE_PX + MARGIN_PX
    legend_top = header_h + title_h + panel_h + caption_h
    img = Image.new("RGB", (width, legend_top + _legend_height()), BACKGROUND)
    draw = ImageDraw.Draw(img)
    clock = f"t = {max(left.time_s, right.time_s):.1f} s"
    draw.text((MARGIN_PX, MARGIN_PX), header, fill=TEXT, font=font)
    draw.text((width - MARGIN_PX - draw.textlength(clock, font=big), MARGIN_PX - 3), clock, fill=TEXT, font=big)
    for k, (side, title) in enumerate(zip((left, right), titles)):
        x = k * (panel_w + MARGIN_PX)
        y = header_h + title_h
        draw.text((x + MARGIN_PX, header_h), title, fill=TEXT, font=big)
        img.paste(Image.fromarray(side.image), (x, y))
        draw.text((x + MARGIN_PX, y + panel_h + 3),
                  f"RSU sent {side.rsu_sent_b:,} B   ego received {side.ego_received_b:,} B", fill=TEXT, font=font)
        if side.outcome:
            text = f"{side.outcome} (t = {side.time_s:.1f} s)"
            w = draw.textlength(text, font=big)
            draw.rectangle((x + MARGIN_PX, y + MARGIN_PX, x + 3 * MARGIN_PX + w, y + MARGIN_PX + 26),
                           fill=OUTCOME_COLOURS[side.outcome])
            draw.text((x + 2 * MARGIN_PX, y + MARGIN_PX + 3), text, fill=(255, 255, 255), font=big)
    _draw_legend(draw, legend_top, width, font)
    return np.asarray(img, dtype=np.uint8)


def side_by_side(left: Sequence[PanelState], right: Sequence[PanelState], titles: tuple[str, str],
                 header: str = "") -> list[np.ndarray]:
    """One frame per step of the longer episode; the shorter side holds its last state."""
    n = max(len(left), len(right))
    return [compose_frame(left[min(k, len(left) - 1)], right[min(k, len(right) - 1)], titles, header)
            for k in range(n)]


def write_side_by_side_gif(path: Path, frames: list[np.ndarray]) -> None:
    """Write ``frames`` at the policy rate (2 frames per second), atomically."""
    tmp = path.with_name(path.stem + ".tmp" + path.suffix)
    write_gif(str(tmp), frames)
    os.replace(tmp, path)

