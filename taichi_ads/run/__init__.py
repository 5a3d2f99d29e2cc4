"""Runs: the one layer that joins `sim/` and `ga/`.

| module | owns |
| --- | --- |
| `evolve` | the generation loop: drive, score, record, breed, checkpoint (one run, or a batch simulated together) |
| `reporters` | the loop's hooks at fixed points of a generation: progress lines, the recorder |
| `evaluate` | `taichi-ads eval` and `run --init-from`: saved drivers driven anywhere |
| `bench` | `taichi-ads bench`: simulator speed, without the GA |
| `memory` | a run's memory estimate, checked before anything is allocated |
| `scenario_check` | `taichi-ads scenario check`: the route checks and a drive of the reference driver |

Imports the floor, `files/`, `scenario/`, `sim/` and `ga/`; nothing of `sweep/`, `view/`, `analysis/`
or the CLI.
"""
