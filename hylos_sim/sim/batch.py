"""Many simulations in lock-step: MuJoCo's batch does the physics of all of them at once.

Each control tick, every world still running does the first half of its tick in Python
(:meth:`.Simulation.begin_tick`: sensors, controller), then :class:`mujoco.batch.Batch` steps all
of them on its thread pool with the GIL released, then each does the second half
(:meth:`.Simulation.end_tick`: stop conditions, probes, logs). The batch is persistent (an MjData
per world inside it) and each world's own MjData is refreshed from it after the physics
(``get_data``), so sensors, probes and logs read exactly what a run on its own reads: the results
are bit-identical to running the same scenarios one at a time (``tests/test_batch.py``).

A world whose controller raises, whose physics diverges (MuJoCo's warnings, NaN, tipover) or
whose step MuJoCo refuses stops with its error; the rest of the batch goes on.

Worlds on different models (terrains) share a batch when their models give MjData the same
layout (``Batch.set_models``); otherwise they are split into one batch per layout.
"""

from __future__ import annotations

import time
import traceback
from typing import Callable

import mujoco
import mujoco.batch as mjb
import numpy as np

from ..errors import SimulationError
from .simulation import RunResult, Simulation

SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


class WorldError(SimulationError):
    """A world of a batch raised something other than a SimulationError (kept with its traceback)."""


def _layout(m: mujoco.MjModel) -> tuple:
    """What MjData's layout depends on, as far as a batch cares: worlds with equal keys share a batch."""
    return (mujoco.mj_stateSize(m, SPEC), m.nq, m.nv, m.nu, m.na, m.nbody, m.ngeom, m.nsensor, m.nsensordata,
            m.nhistory, m.nmocap, m.njnt, m.nconmax, m.njmax, m.narena, m.nbuffer)


class _Group:
    """One mujoco.batch.Batch over worlds whose models share MjData's layout."""

    def __init__(self, sims: list[Simulation], members: list[int], nthread: int):
        self.members = members  # indices into the lock-step's worlds
        models = [sims[k].model for k in members]
        self.batch = mjb.Batch(models[0], len(members), nthread=nthread, persistent=True)
        # the batch reads the worlds' own models, whose sensor flag each tick's segments turn
        self.batch.set_models(models[0] if all(x is models[0] for x in models) else models)
        self.ctrl = self.batch.bind("ctrl")
        for row, k in enumerate(members):  # each world's state, as its own MjData holds it
            mujoco.mj_getState(sims[k].model, sims[k].data, self.batch.state[row], SPEC)
        self._plans: dict[tuple, list] = {}

    def _plan(self, sims: list[Simulation], mine: list[tuple[int, int]]) -> list:
        """Per tick schedule of the worlds ``mine`` (row, k): (segments, rows or None for all, the
        worlds' (row, k, option struct, flags, ctrl indices)); made once per set of live worlds."""
        key = tuple(row for row, _ in mine)
        plan = self._plans.get(key)
        if plan is None:
            by: dict[tuple, list[tuple[int, int]]] = {}
            for row, k in mine:
                by.setdefault(sims[k].segments, []).append((row, k))
            whole = len(mine) == len(self.members) and len(by) == 1
            plan = self._plans[key] = [
                (segments, None if whole else np.array([row for row, _ in rk], dtype=np.int32),
                 [(row, k, *sims[k].sensor_stage, sims[k].idx.ctrl_slice) for row, k in rk])
                for segments, rk in by.items()]
        return plan

    def physics(self, sims: list[Simulation], mine: list[tuple[int, int]], lock: "LockStep") -> None:
        """One tick's physics of the worlds ``mine`` (row, k), segment by segment as each world's
        own loop steps it (:attr:`.Simulation.segments`): the targets written where the latency
        ends, the sensor stage on where sensors are read. Worlds of one schedule (timing, latency,
        samples) step in the same calls; a world MuJoCo refuses stops, the others go on."""
        for segments, rows, worlds in self._plan(sims, mine):
            self._segments(sims, segments, rows, worlds, lock, 0)

    def _segments(self, sims, segments, rows, worlds, lock: "LockStep", first: int) -> None:
        for i in range(first, len(segments)):
            n, on, write = segments[i]
            for row, k, opt, flags, ctrl in worlds:
                if write:
                    self.ctrl[row, ctrl] = sims[k].targets
                opt.disableflags = flags[on]
            if not n:
                continue
            try:
                self.batch.step(rows, nstep=n)
            except mjb.SimulationError as exc:  # these worlds kept their state; the others stepped
                for row in exc.ids:
                    k = self.members[int(row)]
                    opt, flags = sims[k].sensor_stage
                    opt.disableflags = flags[True]  # a stopped world's sensors on
                    lock._stop(k, SimulationError(f"MuJoCo error: {self.batch.error(int(row))}", sims[k].time))
                left = [(row, k) for row, k, *_ in worlds if not lock.done[k]]
                if left:  # the rest of the tick without them
                    ((_, rows, worlds),) = self._plan(sims, left)
                    self._segments(sims, segments, rows, worlds, lock, i + 1)
                return


class LockStep:
    """Run ``sims`` to their ends in lock-step; ``run()`` gives a :class:`.RunResult` per world, in order.

    ``nthread``: the batch's threads (0: every CPU). ``on_tick(k, sim)`` is called after world k's
    tick (recording, progress); if it raises, that world stops with the error.
    """

    def __init__(self, sims: list[Simulation], nthread: int = 0):
        self.sims = sims
        self.errors: list[SimulationError | None] = [None] * len(sims)
        self.done = [False] * len(sims)
        self.groups: list[_Group] = []
        by_layout: dict[tuple, list[int]] = {}
        for k, s in enumerate(sims):
            by_layout.setdefault(_layout(s.model), []).append(k)
        for members in by_layout.values():
            try:
                self.groups.append(_Group(sims, members, nthread))
            except ValueError:  # set_models refused: the layouts differ after all; a batch each
                self.groups += [_Group(sims, [k], nthread) for k in members]
        self._row = {}
        for g in self.groups:
            for row, k in enumerate(g.members):
                self._row[k] = (g, row)

    def _stop(self, k: int, exc: BaseException) -> None:
        self.done[k] = True
        if isinstance(exc, SimulationError):
            self.errors[k] = exc
        else:  # not one of the simulation's own stops: keep it as that world's error, with where it came from
            err = WorldError(f"{type(exc).__name__}: {exc}", self.sims[k].time)
            err.what = f"{type(exc).__name__}: {exc}"
            err.traceback = traceback.format_exc(limit=5)
            self.errors[k] = err

    def step(self, on_tick: Callable[[int, Simulation], None] | None = None) -> bool:
        """One control tick of every world still running; False when none is left."""
        sims = self.sims
        live = []
        for k, s in enumerate(sims):
            if self.done[k]:
                continue
            try:
                if s.begin_tick():
                    live.append(k)
                else:
                    self.done[k] = True
            except Exception as exc:  # a controller that raises stops its world only
                self._stop(k, exc)
        if not live:
            return False
        for g in self.groups:
            mine = [(row, k) for row, k in enumerate(g.members) if k in live]
            if mine:
                g.physics(sims, mine, self)
            mine = [(row, k) for row, k in mine if not self.done[k]]
            for row, k in mine:
                s = sims[k]
                try:
                    g.batch.get_data(row, s.data)
                    s.end_tick()
                    if on_tick is not None:
                        on_tick(k, s)
                except Exception as exc:
                    self._stop(k, exc)
        return not all(self.done)

    def run(self, on_tick: Callable[[int, Simulation], None] | None = None) -> list[RunResult]:
        start = time.perf_counter()
        try:
            while self.step(on_tick):
                pass
        finally:  # each world's external controller process ends with the batch, however it ends
            for s in self.sims:
                s.close()
        wall = time.perf_counter() - start
        return [s.result(self.errors[k], wall) for k, s in enumerate(self.sims)]


def run_lockstep(sims: list[Simulation], nthread: int = 0,
                 on_tick: Callable[[int, Simulation], None] | None = None) -> list[RunResult]:
    """Run ``sims`` in lock-step to their ends (see :class:`LockStep`)."""
    return LockStep(sims, nthread).run(on_tick)
