"""Every file a run leaves, one owner per kind:

| module | owns |
| --- | --- |
| `records` | history.csv, checkpoint.npz, best.npz, summary.json; every write atomic |
| `recordings` | recordings/gen_NNNNNN.npz: the recorded cars' poses per step |
| `rundir` | the run directory: its files listed once, read and validated, one writer through a lock |

Imports only the floor (`config`, `errors`); never Taichi, so `plot`, `analyze` and sweep planning
read runs without starting it (tests/test_layout.py checks).
"""
