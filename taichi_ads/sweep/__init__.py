"""Sweeps: many runs of one base config.

| module | owns |
| --- | --- |
| `plan` | a sweep file planned, validated and resumed; `taichi-ads sweep` |
| `executors` | batches of runs on local worker processes or a dask cluster |

Imports `run/` and the layers below it, and `analysis` for the sweep's analysis at its end.
"""
