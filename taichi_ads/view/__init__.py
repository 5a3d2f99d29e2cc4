"""Pictures of runs:

| module | owns |
| --- | --- |
| `render` | one frame from plain pose arrays (Pillow) |
| `video` | GIF and MP4 writers |
| `animate` | `replay --animate`: recorded generations played into a file |
| `liveview` | `run --view`: a window on the running generation (a reporter) |
| `paths3d` | `replay --glb`: the road surface and the recorded paths in 3D |

Imports `files/`, `scenario/`, `run.reporters` (the live view is a reporter) and `analysis.plots`
(the replay's background); never Taichi.
"""
