"""Scripted walkers' positions and velocities for the whole team, written in CasADi.

`team_walkers` evaluates every `WaypointWalker` from its phase table
(`WaypointWalker.phase_table`) at its time: the lap wrapped for a looping walk, the phase found
as bisect_right over the phase start times minus one, then the phase's constant-acceleration
motion; before the first phase, at rest on the first waypoint. `WaypointWalker.position_at`
and `velocity_at` are its reference. The step kernel's `ActorReader` compiles it and calls it
on the team's arrays. World ENU, metres, seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from cinema_env.symbolic import dual

PHASE_TABLE_HEAD = 7
"""Entries before the phases in a phase table: count, loop, start time, period, waypoint 0."""
PHASE_SIZE = 9
"""Entries per phase: start time, start point (3), direction (3), start speed, acceleration."""
WALKER_OUTPUTS = ("walker_positions", "walker_velocities")
"""The names of `team_walkers`' outputs."""


@dataclass(frozen=True)
class WalkerLayout:
    """The shape of the walkers' concatenated phase tables: per walker its phase count and
    whether it loops."""

    phase_counts: tuple[int, ...]
    loops: tuple[bool, ...]

    def table_size(self) -> int:
        """Length of all phase tables one after the other."""
        return sum(PHASE_TABLE_HEAD + PHASE_SIZE * count for count in self.phase_counts)


def _select(index: ca.SX, values: list[ca.SX]) -> ca.SX:
    """values[index] for an integer-valued index in [0, len(values)) (the last one beyond)."""
    chosen = values[-1]
    for p in range(len(values) - 2, -1, -1):
        chosen = ca.if_else(index == p, values[p], chosen)
    return chosen


@dual(outputs=WALKER_OUTPUTS)
def team_walkers(walker_times: ca.SX, walker_tables: ca.SX, layout: WalkerLayout
                 ) -> tuple[ca.SX, ca.SX]:
    """Positions (3, W) (m) and velocities (3, W) (m/s) of W walkers at walker_times (W,) (s)
    from their phase tables, concatenated in walker_tables (`WalkerLayout.table_size`)."""
    positions, velocities = [], []
    offset = 0
    for w, (count, loop) in enumerate(zip(layout.phase_counts, layout.loops, strict=True)):
        table = walker_tables[offset : offset + PHASE_TABLE_HEAD + PHASE_SIZE * count]
        offset += PHASE_TABLE_HEAD + PHASE_SIZE * count
        start, period, first = table[2], table[3], table[4:7]
        t = walker_times[w]
        if loop:
            t = ca.if_else(t >= start + period, start + ca.fmod(t - start, period), t)
        phases = [table[PHASE_TABLE_HEAD + PHASE_SIZE * p : PHASE_TABLE_HEAD + PHASE_SIZE * (p + 1)]
                  for p in range(count)]
        index = ca.SX(-1)
        for phase in phases:
            index = index + ca.if_else(phase[0] <= t, 1, 0)
        if not phases:
            positions.append(first)
            velocities.append(ca.SX.zeros(3))
            continue
        phase = ca.vertcat(*(_select(index, [ph[e] for ph in phases]) for e in range(PHASE_SIZE)))
        tau = t - phase[0]
        v0, a = phase[7], phase[8]
        distance = v0 * tau + 0.5 * a * tau * tau
        speed = v0 + a * tau
        before = index < 0
        positions.append(ca.vertcat(*(
            ca.if_else(before, first[c] + 0.0 * 0.0, phase[1 + c] + distance * phase[4 + c])
            for c in range(3))))
        velocities.append(ca.vertcat(*(
            ca.if_else(before, 0.0 * 0.0, speed * phase[4 + c]) for c in range(3))))
    n = len(layout.phase_counts)
    return (ca.horzcat(*positions) if n else ca.SX(3, 0),
            ca.horzcat(*velocities) if n else ca.SX(3, 0))
