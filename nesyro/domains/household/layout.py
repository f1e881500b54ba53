"""Seeded randomisation of a scene's hidden state, shared by the built-in scenes.

A :class:`Layout` is data — which items exist, which of them look like what, how many of each
look-alike group are real — and :func:`build_world` turns it and a seed into a :class:`World`.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

from nesyro.envs.base import Task
from nesyro.envs.symbolic_env import World, place_items
from nesyro.symbolic.atoms import Atom, Obj

DRAWERS = ("drawer_top", "drawer_middle", "drawer_bottom")


@dataclass(frozen=True)
class Layout:
    lookalikes: tuple[tuple[str, tuple[str, ...], int], ...]  # (category, names, how many real)
    plain_items: tuple[str, ...]  # items that look like nothing in particular
    occupants: tuple[str, ...]  # items that may start inside a drawer
    surfaces: tuple[str, ...]
    bin: str
    switch: str
    liquid: tuple[tuple[str, str], ...] = ()  # (item, category it looks like) — never real
    locked_drawers: tuple[int, int] = (1, 2)  # how many drawers are locked: a seeded draw
    occupied_probability: float = 0.5
    drawers: tuple[str, ...] = DRAWERS  # the drawer levels, top first


def build_world(layout: Layout, rng: random.Random, task: Task) -> World:
    objects: list[Obj] = []
    state: set[Atom] = {Atom("hand_empty")}
    items: list[str] = []
    for cat, names, n_real in layout.lookalikes:
        real = set(rng.sample(names, n_real))
        for n in names:
            items.append(n)
            state.add(Atom("looks_like", (n, cat)))
            if n in real:
                state.add(Atom("is_a", (n, cat)))
    for n, cat in layout.liquid:
        items.append(n)
        state |= {Atom("looks_like", (n, cat)), Atom("has_liquid", (n,))}
    items.extend(layout.plain_items)
    items.extend(o for o in layout.occupants if o not in items)
    objects += [Obj(n, "item") for n in items]
    objects += [Obj(s, "surface") for s in layout.surfaces]
    drawers = layout.drawers
    objects += [Obj(d, "drawer") for d in drawers]
    objects += [Obj(layout.bin, "bin"), Obj(layout.switch, "switch")]
    # drawers: locks and contents
    # at least as many drawers stay unlocked as the task needs (one item per drawer)
    needed = sum(sg.count for sg in task.goal if sg.relation in ("drawer_open", "in_drawer"))
    lo, hi = layout.locked_drawers
    n_locked = rng.randint(min(lo, len(drawers) - needed), min(hi, len(drawers) - needed))
    for d in rng.sample(drawers, n_locked):
        state.add(Atom("locked", (d,)))
    occupants = list(layout.occupants)
    rng.shuffle(occupants)
    in_drawer: set[str] = set()
    for d in drawers:
        if occupants and rng.random() < layout.occupied_probability:
            o = occupants.pop()
            state.add(Atom("in_drawer", (o, d)))
            in_drawer.add(o)
        else:
            state.add(Atom("empty", (d,)))
    table = layout.surfaces[0]
    on_table = [n for n in items if n not in in_drawer]
    state |= {Atom("at", (n, table)) for n in on_table}
    state.add(Atom("lit"))  # a task that starts dark forces not lit() (Task.forced)
    return World(tuple(sorted(objects)), frozenset(state), place_items(rng, on_table))
