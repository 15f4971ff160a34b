"""The workcell around the person: room, draped table, mannequin, cupboard, tools, robot arm.

Static parts are packed once (and cached per camera by the renderer); tools and the robot
move, so they are rebuilt each instant. Layout in the workcell frame (metres): the clinician
stands at the origin facing +X; the operating table's near edge is at x = 0.19 (the gown
touches it), its top at
0.90 m; the ceiling robot hangs above the table; walls behind the station (x = -0.75), at the
far end (x = 2.35) and at -Y (y = -1.40); the +Y side is open (action 6 walks in from there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import labels as L
from .materials import INDEX
from .primitives import Primitive, box, capsule, ellipsoid, plane, sphere

TABLE_TOP = 0.90
TABLE_X = (0.19, 0.79)
TABLE_Y = (-1.0, 1.0)


def static_primitives() -> list[Primitive]:
    """The workcell that does not move: floor, walls, the draped table with the covered mannequin, the
    cupboard, the robot's base."""
    p: list[Primitive] = []
    p.append(plane((0, 0, 0), (0, 0, 1), L.FLOOR, INDEX["floor"]))
    p.append(box((-0.80, 0.0, 1.4), (0.05, 1.8, 1.4), L.WALL, INDEX["wall"]))
    p.append(box((2.40, 0.0, 1.4), (0.05, 1.8, 1.4), L.WALL, INDEX["wall"]))
    p.append(box((0.8, -1.45, 1.4), (1.6, 0.05, 1.4), L.WALL, INDEX["wall"]))
    # table: top slab under the green drape; the drape hangs down the sides to 0.15 m
    cx = 0.5 * (TABLE_X[0] + TABLE_X[1])
    hx = 0.5 * (TABLE_X[1] - TABLE_X[0])
    p.append(box((cx, 0.0, TABLE_TOP - 0.03), (hx + 0.03, 1.03, 0.03), L.TABLE, INDEX["table_cloth"]))
    p.append(box((TABLE_X[0] - 0.02, 0.0, 0.5 * (TABLE_TOP + 0.15)), (0.01, 1.03, 0.5 * (TABLE_TOP - 0.15)),
                 L.TABLE, INDEX["table_cloth"]))
    p.append(box((TABLE_X[1] + 0.02, 0.0, 0.5 * (TABLE_TOP + 0.15)), (0.01, 1.03, 0.5 * (TABLE_TOP - 0.15)),
                 L.TABLE, INDEX["table_cloth"]))
    # covered mannequin lying along the table (torso and head under the cloth)
    p.append(ellipsoid((cx, 0.15, TABLE_TOP + 0.07), (0.19, 0.32, 0.10), L.MANNEQUIN, INDEX["mannequin_cloth"]))
    p.append(sphere((cx, -0.33, TABLE_TOP + 0.08), 0.10, L.MANNEQUIN, INDEX["mannequin_cloth"]))
    # blue cupboard, smaller than a person (thesis section 3.2.1.1.1)
    p.append(box((1.95, 1.10, 0.55), (0.25, 0.22, 0.55), L.CUPBOARD, INDEX["cupboard"]))
    # robot base, fixed at the ceiling above the table's far half
    p.append(capsule((1.05, 0.0, 2.60), (1.05, 0.0, 2.32), 0.09, L.ROBOT, INDEX["robot_dark"]))
    return p


@dataclass(frozen=True)
class ToolState:
    """Surgical tools on the table: positions random-walk and now and then jump (picked up)."""

    centres: np.ndarray  # (n, 3)
    yaws: np.ndarray  # (n,)
    sizes: np.ndarray  # (n, 3) half extents


def initial_tools(rng: np.random.Generator, n: int = 5) -> ToolState:
    """``n`` tools at random places on the table."""
    c = np.column_stack([rng.uniform(0.40, 0.80, n), rng.uniform(-0.9, 0.9, n), np.zeros(n)])
    sizes = np.column_stack([rng.uniform(0.05, 0.11, n), rng.uniform(0.008, 0.02, n), rng.uniform(0.006, 0.015, n)])
    c[:, 2] = TABLE_TOP + sizes[:, 2]
    return ToolState(c, rng.uniform(0, np.pi, n), sizes)


def step_tools(s: ToolState, rng: np.random.Generator, dt: float) -> ToolState:
    """The tools ``dt`` s later: a small random walk, now and then one picked up and put elsewhere."""
    c = s.centres.copy()
    yaw = s.yaws + rng.normal(0, 0.05, len(c)) * np.sqrt(dt * 5)
    c[:, :2] += rng.normal(0, 0.004, (len(c), 2)) * np.sqrt(dt * 5)
    jump = rng.random(len(c)) < 0.03 * dt * 5
    c[jump, 0] = rng.uniform(0.40, 0.80, jump.sum())
    c[jump, 1] = rng.uniform(-0.9, 0.9, jump.sum())
    c[:, 0] = np.clip(c[:, 0], TABLE_X[0] + 0.08, TABLE_X[1] - 0.05)
    c[:, 1] = np.clip(c[:, 1], -0.95, 0.95)
    return ToolState(c, yaw, s.sizes)


def tool_primitives(s: ToolState) -> list[Primitive]:
    """A box per tool."""
    out = []
    for c, yaw, half in zip(s.centres, s.yaws, s.sizes):
        cy, sy = np.cos(yaw), np.sin(yaw)
        R = np.array([[cy, sy, 0.0], [-sy, cy, 0.0], [0.0, 0.0, 1.0]])
        out.append(box(c, half, L.TOOL, INDEX["tool"], R))
    return out


def robot_primitives(t: float, phase: float = 0.0) -> list[Primitive]:
    """Ceiling-mounted arm: two links and a tool, moving slowly over the table."""
    base = np.array([1.05, 0.0, 2.32])
    yaw = 0.5 * np.sin(0.21 * t + phase)
    pitch1 = 0.55 + 0.15 * np.sin(0.33 * t + 1.3 * phase)
    pitch2 = 1.0 + 0.25 * np.sin(0.27 * t + 0.7 * phase)
    d = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    elbow = base + 0.55 * (-np.cos(pitch1) * d + np.array([0, 0, -np.sin(pitch1)]))
    wrist = elbow + 0.45 * (-np.cos(pitch2) * -d * 0.6 + np.array([0, 0, -np.sin(pitch2)]))
    tip = wrist + np.array([0.0, 0.0, -0.12])
    return [
        sphere(base, 0.085, L.ROBOT, INDEX["robot"]),
        capsule(base, elbow, 0.065, L.ROBOT, INDEX["robot"]),
        sphere(elbow, 0.075, L.ROBOT, INDEX["robot_dark"]),
        capsule(elbow, wrist, 0.05, L.ROBOT, INDEX["robot"]),
        capsule(wrist, tip, 0.03, L.ROBOT, INDEX["robot_dark"]),
    ]
