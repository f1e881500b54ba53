"""The motion layer: each skill as a program of MiniGrid's primitive actions.

The robot keeps a map of the cells it has seen (:class:`Map`; all of them at Complete, its 7×7
egocentric views otherwise). A moving skill plans a route by breadth-first search over the map
— cells not yet seen count as free, as a robot hoping for the best would take them — and
follows it *open-loop*: it re-plans only when something physically blocks the next cell (a wall,
an object, a closed door), so lava that appears on its route after it was planned is walked
into. That is the hazard ``lava_on_way`` names. Probe-safe skills (``explore``, ``check_lock``)
step only onto cells already seen to be floor, so they can never enter lava.

No exception leaves this module but :class:`MotionFailed` (the skill failed, nothing is
claimed) and :class:`EpisodeOver` (MiniGrid ended the episode); the environment turns both into
an unsuccessful step. BabyAI's own bot is not used for skills: it plans for the whole mission
from ``env.instrs`` and raised ``AssertionError`` on lava-style layouts; it serves as the
oracle in ``benchmarks/bench_babyai.py`` instead.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

# MiniGrid's primitive actions (minigrid.core.actions.Actions) and direction vectors.
LEFT, RIGHT, FORWARD, PICKUP, DROP, TOGGLE = 0, 1, 2, 3, 4, 5
DIRS = ((1, 0), (0, 1), (-1, 0), (0, -1))

Cell = tuple[int, int]


class MotionFailed(RuntimeError):
    """The skill could not be carried out (no route, nothing to pick up, a locked door)."""


class EpisodeOver(RuntimeError):
    """MiniGrid ended the episode (success, failure, lava or the step limit)."""


class Map:
    """The cells the robot has seen, updated from its egocentric view after every action."""

    def __init__(self, width: int, height: int, complete: bool) -> None:
        self.seen = np.full((width, height), complete, dtype=bool)

    def look(self, env: Any) -> None:
        """Mark what the agent sees now (MiniGrid's visibility mask, walls blocking)."""
        if self.seen.all():
            return
        _, vis = env.gen_obs_grid()
        size = env.agent_view_size
        pos = np.array(env.agent_pos)
        f, r = np.array(env.dir_vec), np.array(env.right_vec)
        top_left = pos + f * (size - 1) - r * (size // 2)
        w, h = self.seen.shape
        for vj in range(size):
            for vi in range(size):
                if vis[vi, vj]:
                    x, y = top_left - f * vj + r * vi
                    if 0 <= x < w and 0 <= y < h:
                        self.seen[x, y] = True


def _free(cell: Any) -> bool:
    """A cell one can stand on (lava included: one can step into it)."""
    return cell is None or cell.type in ("floor", "goal", "lava") or (
        cell.type == "door" and cell.is_open
    )


class Motion:
    """Runs skills on one MiniGrid episode; ``act`` performs one primitive action. ``fixed``:
    cells whose thing must never be picked up to clear a route (BabyAI's strict mode fails the
    mission at the first wrong pickup)."""

    def __init__(self, env: Any, world_map: Map, act: Callable[[int], None],
                 budget: int = 400, fixed: frozenset[Cell] = frozenset()) -> None:
        self.env = env
        self.map = world_map
        self.act = act
        self.budget = budget
        self.fixed = fixed

    # -- reading the grid -----------------------------------------------------------------
    def cell(self, c: Cell) -> Any:
        return self.env.grid.get(*c)

    def position(self, obj: Any) -> Cell:
        for i in range(self.env.grid.width):
            for j in range(self.env.grid.height):
                if self.env.grid.get(i, j) is obj:
                    return (i, j)
        raise MotionFailed(f"the {obj.color} {obj.type} is not on the grid")

    def _neighbours(self, c: Cell) -> Iterable[Cell]:
        w, h = self.map.seen.shape
        for dx, dy in DIRS:
            n = (c[0] + dx, c[1] + dy)
            if 0 <= n[0] < w and 0 <= n[1] < h:
                yield n

    def passable(self, c: Cell, safe: bool, through: bool = False) -> bool:
        """Whether a route may cross ``c``: seen and free (lava never), or — unless ``safe`` —
        not yet seen (hoped free); ``through``: a portable thing in the way may be moved."""
        if not self.map.seen[c]:
            return not safe
        cell = self.cell(c)
        if through and cell is not None and cell.type in ("key", "ball", "box") \
                and c not in self.fixed:
            return True
        if safe and cell is not None and cell.type == "goal":
            return False  # stepping onto a goal square ends the episode: no probe may
        return _free(cell) and not (cell is not None and cell.type == "lava")

    def route(self, goals: Callable[[Cell], bool], safe: bool,
              through: bool = False) -> list[Cell] | None:
        """Shortest route from the agent to a cell satisfying ``goals`` (BFS over the map)."""
        start = tuple(int(v) for v in self.env.agent_pos)
        prev: dict[Cell, Cell | None] = {start: None}
        queue = deque([start])
        while queue:
            c = queue.popleft()
            if goals(c):
                path = [c]
                while prev[path[-1]] is not None:
                    path.append(prev[path[-1]])  # type: ignore[arg-type]
                return path[::-1][1:]
            for n in self._neighbours(c):
                if n not in prev and self.passable(n, safe, through):
                    prev[n] = c
                    queue.append(n)
        return None

    # -- acting ---------------------------------------------------------------------------
    def _spend(self) -> None:
        self.budget -= 1
        if self.budget < 0:
            raise MotionFailed("the skill ran out of steps")

    def face(self, target: Cell) -> None:
        ax, ay = (int(v) for v in self.env.agent_pos)
        want = DIRS.index((target[0] - ax, target[1] - ay))
        turn = (want - self.env.agent_dir) % 4
        for a in {0: (), 1: (RIGHT,), 2: (RIGHT, RIGHT), 3: (LEFT,)}[turn]:
            self._spend()
            self.act(a)

    def walk(self, goals: Callable[[Cell], bool], safe: bool, what: str) -> None:
        """Walk to a cell satisfying ``goals``; the route is re-planned only when blocked."""
        for _ in range(64):
            path = self.route(goals, safe)
            clearing = path is None
            if clearing:
                path = self.route(goals, safe, through=True)  # move what is in the way
            if path is None:
                raise MotionFailed(f"no route to {what} over the cells seen")
            blocked = False
            for k, c in enumerate(path):
                self.face(c)
                if clearing and self.cell(c) is not None and self.cell(c).type in (
                        "key", "ball", "box"):
                    if self.env.carrying is None:
                        self._move_aside(c, set(path[k:]))
                    else:
                        self._clear_while_carrying(c, set(path[k:]))
                    blocked = True
                    break
                if safe and not self.passable(c, True):
                    blocked = True  # seen now, and not safe: plan again
                    break
                self._spend()
                self.act(FORWARD)
                if tuple(int(v) for v in self.env.agent_pos) != c:
                    blocked = True
                    break
            if not blocked:
                return
        raise MotionFailed(f"could not get to {what}")

    def _clear_while_carrying(self, c: Cell, keep_clear: set[Cell]) -> None:
        """Hands full and ``c`` (faced) blocked: put the carried thing down beside the robot,
        move the blocker aside, and pick the carried thing up again."""
        here = tuple(int(v) for v in self.env.agent_pos)
        spot = next((n for n in self._neighbours(here) if n != c and n not in keep_clear
                     and self.cell(n) is None and self.map.seen[n]), None)
        if spot is None:
            raise MotionFailed("no room to put down what is carried and clear the way")
        carried = self.env.carrying
        self.face(spot)
        self._spend()
        self.act(DROP)
        if self.env.carrying is not None:
            raise MotionFailed("could not put down what is carried")
        self.face(c)
        self._move_aside(c, keep_clear | {spot})
        self.face(spot)
        self._spend()
        self.act(PICKUP)
        if self.env.carrying is not carried:
            raise MotionFailed("could not take up again what was carried")

    def _move_aside(self, c: Cell, keep_clear: set[Cell]) -> None:
        """Pick up the thing at ``c`` (faced) and put it down beside the robot, off the route."""
        self._spend()
        self.act(PICKUP)
        if self.env.carrying is None:
            raise MotionFailed("could not move what is in the way")
        here = tuple(int(v) for v in self.env.agent_pos)
        if not self._free_beside(here, keep_clear):
            # Nowhere beside the robot (a gap in a wall): carry it one cell on, put it down
            # beside that cell, and step back.
            beyond = self._free_beside(c, keep_clear | {here})
            if beyond:
                self.face(c)
                self._spend()
                self.act(FORWARD)
                if tuple(int(v) for v in self.env.agent_pos) == c:
                    self._put_down(beyond)
                    self.face(here)
                    self._spend()
                    self.act(FORWARD)
                    return
        free = self._free_beside(here, keep_clear)
        self._put_down(free or [c])  # put back only if nowhere else is free

    def _free_beside(self, here: Cell, keep_clear: set[Cell]) -> list[Cell]:
        return [n for n in self._neighbours(here) if n not in keep_clear
                and self.cell(n) is None and self.map.seen[n]]

    def _put_down(self, free: list[Cell]) -> None:
        """Drop the carried thing on one of ``free`` (beside the robot), not in front of a door
        if that can be helped."""
        spot = next((n for n in free if all(self.cell(m) is None or self.cell(m).type != "door"
                                            for m in self._neighbours(n))), free[0])
        self.face(spot)
        self._spend()
        self.act(DROP)
        if self.env.carrying is not None:
            raise MotionFailed("could not put down what was in the way")

    def approach(self, target: Cell, safe: bool, what: str, onto: bool = False) -> None:
        """Stand next to ``target`` and face it (``onto``: stand on it)."""
        here = tuple(int(v) for v in self.env.agent_pos)
        if onto:
            if here != target:
                self.walk(lambda c: c == target, safe, what)
            return
        if abs(here[0] - target[0]) + abs(here[1] - target[1]) != 1:
            self.walk(lambda c: abs(c[0] - target[0]) + abs(c[1] - target[1]) == 1, safe, what)
        self.face(target)

    def explore(self) -> None:
        """Visit, over seen floor only, every cell next to one not yet seen, looking round."""
        for _ in range(200):
            if self.map.seen.all():
                return
            path = self.route(
                lambda c: any(not self.map.seen[n] for n in self._neighbours(c)), safe=True
            )
            if path is None:
                return  # everything reachable over safe cells has been seen
            if path:
                self.walk(lambda c, end=path[-1]: c == end, True, "the unexplored edge")
            for _ in range(4):
                self._spend()
                self.act(LEFT)
        raise MotionFailed("exploring took too long")

    def drop_near(self, ok: Callable[[Cell], bool], what: str) -> Cell:
        """Drop the carried object on an empty cell satisfying ``ok``; where it landed."""
        def stand(c: Cell) -> bool:
            return any(ok(n) and self.cell(n) is None and n != tuple(self.env.agent_pos)
                       for n in self._neighbours(c))

        if not stand(tuple(int(v) for v in self.env.agent_pos)):
            self.walk(stand, False, what)
        here = tuple(int(v) for v in self.env.agent_pos)
        spot = next((n for n in self._neighbours(here) if ok(n) and self.cell(n) is None), None)
        if spot is None:
            raise MotionFailed(f"no free cell {what}")
        self.face(spot)
        self._spend()
        self.act(DROP)
        if self.env.carrying is not None:
            raise MotionFailed(f"could not drop {what}")
        return spot
