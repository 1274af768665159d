"""`HardwareRunner`: the env's shape (observations in, normalised actions out, per drone) on
real drones, one `Link` per drone and a `SubjectSource` for the subjects.

Each step maps every action through `cinema_env.model.action_to_input` (the one mapping),
hands it to the drone's link, waits for the next tick of the control clock
(``scenario.control_hz``; wall time, or a `lockstep.LockstepClock` as `clock` with its
`wait_until`), reads every link's telemetry and the fresh subject
measurements, and builds the observations with `cinema_env.shot_tracker.ShotTracker`, the
env's own shot pipeline (live shots, events, subject filters, theta*, observation rows), fed
measured states instead of simulated ones. A policy cannot tell this from `CinemaParallelEnv`
(there are no rewards: the world is real).
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium
import numpy as np

from cinema_env.hardware.link import DroneState, DroneTelemetry, Link, LinkLostError
from cinema_env.hardware.subjects import SubjectSource
from cinema_env.model import DEFAULT_PARAMS, QuadrotorParams, action_to_input
from cinema_env.scene import Scenario
from cinema_env.shot_tracker import ShotTracker

_LOG = logging.getLogger(__name__)


def measured_tracker(scenario: Scenario) -> ShotTracker:
    """A shot tracker of `scenario` for measured drone states and subject positions (it adds
    no simulated noise)."""
    tracker = ShotTracker(scenario, simulated_noise=False)
    tracker.bind()
    return tracker


def drone_arrays(states: Sequence[DroneState]) -> tuple[np.ndarray, np.ndarray]:
    """The drones' model states (M, 10) and linear velocities (M, 3) (world ENU, SI)."""
    return (np.array([st.model_state() for st in states]).reshape(-1, 10),
            np.array([st.velocity for st in states], dtype=float).reshape(-1, 3))


@dataclass
class RunLog:
    """What `HardwareRunner.run` recorded, step by step (times in s since reset)."""

    times_s: list[float] = field(default_factory=list)
    states: dict[str, list[np.ndarray]] = field(default_factory=dict)
    """Per agent, the model state x (10,) from telemetry at each step."""
    contour_errors_m: dict[str, list[float]] = field(default_factory=dict)
    late_steps: int = 0
    """Steps whose tick had already passed when the policy answered."""
    ended_by: str = "duration"
    """"duration", "alarm <agent>", "link lost", "interrupted" or "error"."""
    dropped: dict[str, dict[str, int]] = field(default_factory=dict)
    """Per agent, the packets its link dropped by `link.Drop` reason, read at the end."""


class HardwareRunner:
    """Fly `scenario`'s shot with one link per agent (``drone_0`` ...)."""

    def __init__(
        self, scenario: Scenario, links: Mapping[str, Link], subjects: SubjectSource, *,
        params: QuadrotorParams = DEFAULT_PARAMS, telemetry_timeout_s: float = 0.5,
        ready_timeout_s: float = 10.0, clock: Callable[[], float] = time.monotonic,
        wait_until: Callable[[float], None] | None = None,
    ) -> None:
        self.scenario = scenario
        self.tracker = measured_tracker(scenario)
        self.possible_agents = list(self.tracker.agents)
        if set(links) != set(self.possible_agents):
            raise ValueError(f"links must be given for {self.possible_agents}, got {sorted(links)}")
        self.agents = list(self.possible_agents)
        self.links = dict(links)
        self.subjects = subjects
        self.params = params
        self.layout = self.tracker.layout
        self.control_dt_s = 1.0 / scenario.control_hz
        self.telemetry_timeout_s = telemetry_timeout_s
        self.ready_timeout_s = ready_timeout_s
        self.start_time_s: float | None = None
        """Clock time (s) of the last reset: time 0 of the shot."""
        self._clock = clock
        self._wait_until = self._sleep_until if wait_until is None else wait_until
        self._step_count = 0
        self._states: list[DroneTelemetry] = []

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        """As the env's: the float32 Box of `cinema_env.observation`."""
        return self.layout.space()

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        """As the env's: Box(-1, 1, (6,), float32)."""
        return gymnasium.spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float32)

    def reset(self) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Wait (up to `ready_timeout_s`) for every drone's telemetry and every subject's first
        measurement, then start the shot clock; nothing is sent to the drones."""
        self._states = self._wait_ready()
        measurements = self.subjects.fresh()
        observations = self.tracker.reset_measured(
            *drone_arrays(self._states), [np.asarray(m) for m in measurements if m is not None]
        )
        self.start_time_s = self._clock()
        self._step_count = 0
        return observations, self._infos(0.0, late=False)

    def _wait_ready(self) -> list[DroneTelemetry]:
        """Every link's telemetry once it and every subject's first measurement are there."""
        deadline = time.monotonic() + self.ready_timeout_s
        while True:
            telemetry = [self.links[a].telemetry() for a in self.possible_agents]
            usable = all(t is not None and t.is_finite() for t in telemetry)
            if usable and self.subjects.seen_all():
                break
            if time.monotonic() > deadline:
                agents = self.possible_agents
                missing = [
                    a for a, t in zip(agents, telemetry, strict=True)
                    if t is None or not t.is_finite()
                ]
                raise LinkLostError(
                    f"not ready after {self.ready_timeout_s} s: no finite telemetry from {missing} "
                    f"or a subject never measured"
                )
            time.sleep(0.01)
        return [t for t in telemetry if t is not None]

    def step(
        self, actions: Mapping[str, np.ndarray]
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Send every action, wait for the next control tick, observe. `LinkLostError` when a
        link's telemetry is older than `telemetry_timeout_s` or its heartbeat is gone."""
        if self.start_time_s is None:
            raise RuntimeError("step() before reset()")
        for agent in self.possible_agents:
            if agent not in actions:
                raise ValueError(f"missing action for agent {agent!r}")
            a = np.asarray(actions[agent], dtype=float)
            if a.shape != (6,) or not np.all(np.isfinite(a)):
                raise ValueError(f"action for {agent!r} must be 6 finite numbers, got {a}")
            self.links[agent].send_input(action_to_input(np.clip(a, -1.0, 1.0), self.params))
        self._step_count += 1
        tick = self.start_time_s + self._step_count * self.control_dt_s
        late = self._clock() > tick
        self._wait_until(tick)
        now = self._clock()
        states = []
        for agent in self.possible_agents:
            link = self.links[agent]
            telemetry = link.telemetry()
            if not link.status().connected or telemetry is None:
                raise LinkLostError(f"{agent}: heartbeat lost")
            if not time.monotonic() - telemetry.received_s <= self.telemetry_timeout_s:
                raise LinkLostError(f"{agent}: telemetry older than {self.telemetry_timeout_s} s")
            if not telemetry.is_finite():
                raise LinkLostError(
                    f"{agent}: non-finite telemetry {telemetry.model_state().tolist()}"
                )
            states.append(telemetry)
        self._states = states
        time_s = now - self.start_time_s
        observations = self.tracker.update_measured(
            time_s, *drone_arrays(states), self.subjects.fresh()
        )
        return observations, self._infos(time_s, late)

    def _sleep_until(self, tick_s: float) -> None:
        """Real time: sleep until `clock` reads `tick_s`."""
        while (remaining := tick_s - self._clock()) > 0:
            time.sleep(min(remaining, 0.002))

    def run(self, policy: Any, duration_s: float | None = None) -> RunLog:
        """Take control of every drone, reset, fly `policy` for `duration_s` (default: the
        scenario's), then stop every link (land, disarm on the ground, close) — also on
        Ctrl-C and on any exception, which is re-raised. A policy whose ``last_stats[agent]
        .alarm`` rises makes that drone land and ends the run."""
        duration = self.scenario.duration_s if duration_s is None else duration_s
        log = RunLog(
            states={a: [] for a in self.possible_agents},
            contour_errors_m={a: [] for a in self.possible_agents},
        )
        try:
            self._wait_ready()
            for link in self.links.values():
                link.take_control()
            observations, infos = self.reset()  # the shot clock starts once every drone is ours
            policy.reset()
            self._record(log, infos)
            for _ in range(round(duration / self.control_dt_s)):
                actions = policy.act(observations)
                alarmed = [
                    a for a, s in getattr(policy, "last_stats", {}).items()
                    if getattr(s, "alarm", False)
                ]
                if alarmed:
                    for agent in alarmed:
                        self.links[agent].land()
                    log.ended_by = f"alarm {' '.join(alarmed)}"
                    break
                observations, infos = self.step(actions)
                self._record(log, infos)
        except KeyboardInterrupt:
            log.ended_by = "interrupted"
            raise
        except LinkLostError:
            log.ended_by = "link lost"
            raise
        except Exception:
            log.ended_by = "error"
            raise
        finally:
            _LOG.info("run ended by %s: stopping every link", log.ended_by)
            for agent, link in self.links.items():
                with contextlib.suppress(Exception):  # a broken link must still be stopped
                    log.dropped[agent] = dict(link.status().dropped)
                try:
                    link.stop()
                except Exception:
                    _LOG.exception("%s: stop failed", agent)
        return log

    def _infos(self, time_s: float, late: bool) -> dict[str, dict[str, Any]]:
        contour = self.tracker.contour_errors(np.array([st.position for st in self._states]))
        progress = self.tracker.progress
        return {
            agent: {
                "time_s": time_s,
                "progress_m": float(progress[i]),
                "contour_error_m": float(contour[i]),
                "state": self._states[i].model_state(),
                "late": late,
            }
            for i, agent in enumerate(self.possible_agents)
        }

    def _record(self, log: RunLog, infos: dict[str, dict[str, Any]]) -> None:
        first = infos[self.possible_agents[0]]
        log.times_s.append(first["time_s"])
        log.late_steps += int(first["late"])
        for agent, info in infos.items():
            log.states[agent].append(info["state"])
            log.contour_errors_m[agent].append(info["contour_error_m"])
