"""Several single-ego worlds stepped in lock-step, in this process or in a worker process.

A vector env (:mod:`.single_ego_vector`) splits its worlds into shares; each share is a
:class:`WorldShare` (its worlds step one after the other in this process) or a
:class:`WorkerShare` (the same share served by a worker process over a pipe). Both
answer the same two-phase protocol, ``send(method, *args)`` then ``receive()``, so the
vector env sends a step to every share before it waits for any: the worker processes
step their worlds at the same time, and one process of worlds is the same code with
no pipe. A share's results are plain per-world lists (observations, rewards, infos);
the vector env batches them.

The seeds are the vector env's business: a share resets a world with the seed it is
given, and a step carries each world's next episode seed for the auto-reset, so the
seeding rule lives in one place.

Workers are ``spawn``-safe: the process target is a module-level function whose
arguments (the :class:`WorldSpec` and the world indices) pickle. An exception in a
worker comes back over the pipe and is raised in the parent, with the worker's
traceback as a note; the worker keeps serving.
"""

from __future__ import annotations

import multiprocessing
import pickle
import traceback
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from coopdrive.environment.context import EgoContext
from coopdrive.policies.single_ego import SingleEgoEnv

WORKER_JOIN_S = 10.0  # [s] a closing worker's time to exit before it is terminated


@dataclass(frozen=True)
class WorldSpec:
    """How to build one world: ``SingleEgoEnv(scenario, rsu, **options)``; picklable, so
    a spawned worker builds its worlds from it."""

    scenario: str
    rsu: str
    observe_speed: bool = False
    observe_ego_status: bool = False
    overrides: tuple[str, ...] = ()

    def build(self) -> SingleEgoEnv:
        return SingleEgoEnv(self.scenario, self.rsu, observe_speed=self.observe_speed,
                            observe_ego_status=self.observe_ego_status, overrides=self.overrides)


class StepResult(NamedTuple):
    """One lock-step of a share, per world in share order. ``obs``/``infos`` are the next
    episode's first ones where a world finished (it was reset in the same step);
    ``final`` holds the finished episode's last (observation, info), else None."""

    obs: list[dict[str, np.ndarray]]
    rewards: list[float]
    terminations: list[bool]
    truncations: list[bool]
    infos: list[dict[str, Any]]
    final: list[tuple[dict[str, np.ndarray], dict[str, Any]] | None]


class WorldShare:
    """The worlds ``indices`` of a vector env, stepped one after the other in this
    process (also what a worker process serves)."""

    def __init__(self, spec: WorldSpec, indices: list[int]):
        self.indices = list(indices)
        self.envs = [spec.build() for _ in self.indices]
        self._result: Any = None

    # The vector env's protocol: ``send`` runs the call at once, ``receive`` hands over its result.
    def send(self, method: str, *args: Any) -> None:
        self._result = getattr(self, method)(*args)

    def receive(self) -> Any:
        result, self._result = self._result, None
        return result

    def spaces(self):
        """The learner's (observation space, action space), the same in every world."""
        return self.envs[0].observation_space, self.envs[0].action_space

    def reset(self, seeds: list[int | None], mask: list[bool]) -> list[tuple[dict[str, np.ndarray], dict] | None]:
        """Reset world k of the share with ``seeds[k]`` where ``mask[k]``: its
        (observation, info), None where it was not reset."""
        return [env.reset(seed=seed) if reset else None for env, seed, reset in zip(self.envs, seeds, mask)]

    def step(self, actions: np.ndarray, next_seeds: list[int | None] | None) -> StepResult:
        """Step world k with ``actions[k]``; a world whose episode ends is reset at once
        with ``next_seeds[k]`` (Gymnasium's same-step auto-reset), or left as it is where
        ``next_seeds`` is None (no auto-reset: the caller resets it)."""
        out = StepResult([], [], [], [], [], [])
        for k, (env, action) in enumerate(zip(self.envs, actions)):
            obs, reward, terminated, truncated, info = env.step(action)
            final = None
            if (terminated or truncated) and next_seeds is not None:
                seed = next_seeds[k]
                final = (obs, info)
                obs, info = env.reset(seed=seed)
            for column, value in zip(out, (obs, float(reward), bool(terminated), bool(truncated), info, final)):
                column.append(value)
        return out

    def contexts(self, privileged: bool) -> list[EgoContext]:
        """Each world's learner context (:meth:`CoopDriveEnv.ego_context`)."""
        return [env.multi.ego_context(env.learner, privileged=privileged) for env in self.envs]

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _serve(conn, spec: WorldSpec, indices: list[int]) -> None:
    """A worker process: build the share, then answer ``(method, args)`` messages with
    ``("ok", result)`` or ``("error", exception, traceback)`` until ``close``."""
    try:
        share = WorldShare(spec, indices)
        conn.send(("ok", share.spaces()))
    except BaseException as e:  # noqa: BLE001  (the parent raises it)
        conn.send(("error", _picklable(e), traceback.format_exc()))
        conn.close()
        return
    while True:
        try:
            method, args = conn.recv()
        except EOFError:  # the parent went away
            break
        if method == "close":
            share.close()
            conn.send(("ok", None))
            break
        try:
            share.send(method, *args)
            conn.send(("ok", share.receive()))
        except BaseException as e:  # noqa: BLE001
            conn.send(("error", _picklable(e), traceback.format_exc()))
    conn.close()


def _picklable(e: BaseException) -> BaseException:
    """``e`` itself where it survives pickling, else a RuntimeError with its words."""
    try:
        pickle.loads(pickle.dumps(e))
        return e
    except Exception:  # noqa: BLE001
        return RuntimeError(f"{type(e).__name__}: {e}")


class WorkerShare:
    """The worlds ``indices`` served by a worker process (``start_method`` as in
    :mod:`multiprocessing`); the same protocol as :class:`WorldShare`."""

    def __init__(self, spec: WorldSpec, indices: list[int], number: int, start_method: str):
        self.indices = list(indices)
        self.name = f"vector env worker {number} (worlds {self.indices[0]}..{self.indices[-1]})"
        ctx = multiprocessing.get_context(start_method)
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_serve, args=(child, spec, self.indices), name=self.name, daemon=True)
        self.process.start()
        child.close()  # the worker holds its end; EOF here then means it died
        self._spaces = self.receive()

    def send(self, method: str, *args: Any) -> None:
        self.conn.send((method, args))

    def receive(self) -> Any:
        try:
            status, *payload = self.conn.recv()
        except EOFError:
            self.process.join(timeout=1.0)
            raise RuntimeError(f"{self.name} died (exit code {self.process.exitcode})") from None
        if status == "error":
            error, worker_traceback = payload
            error.add_note(f"raised in {self.name}:\n{worker_traceback}")
            raise error
        return payload[0]

    def spaces(self):
        return self._spaces

    def close(self) -> None:
        """Ask the worker to close its worlds and exit; terminate it if it does not."""
        if self.process.is_alive():
            try:
                self.send("close")
                if self.conn.poll(WORKER_JOIN_S):
                    self.conn.recv()
            except (BrokenPipeError, EOFError, OSError):
                pass
            self.process.join(timeout=WORKER_JOIN_S)
            if self.process.is_alive():
                self.process.terminate()
                self.process.join()
        self.conn.close()
