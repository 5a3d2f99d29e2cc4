"""`taichi-ads run --view`: a window showing the current generation's cars while the run evolves.

A reporter: between kernel launches it reads the first scenario's poses (at most MAX_FPS times a
second) and paints them with the animation's `FrameRenderer`, plus a fitness-per-generation curve.
The run never waits for the paint clock: without --view-realtime a launch is as long as ever and
the view shows what it finds between launches; with it, launches shrink to a frame's worth of
steps and the loop sleeps so that simulated time runs at 1x. Nothing here writes a run file, so
the run's results are the same with or without the window.

Keys: space pause (the evolution waits), f follow the best car / whole map, + and - zoom,
q (or closing the window) closes the view and the run goes on without it. Never imports Taichi.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
from PIL import ImageDraw

from .errors import UserError
from .reporters import Generation, Reporter

MAX_FPS = 30.0
CURVE_BOX = (240, 110)  # the fitness curve's size [px], bottom left above the credit line


def check_display() -> None:
    """One line and exit 2 when no window can open (a headless server), before the run starts."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise UserError("--view needs a display (no DISPLAY is set); on a headless machine record the run "
                        "and watch it with: taichi-ads replay RUN_DIR --animate --out run.gif")
    try:
        import pygame  # noqa: F401 (only: is it installed)
    except ImportError:
        raise UserError("--view needs pygame-ce: pip install pygame-ce") from None


class LiveView(Reporter):
    """The window; `frames_dir` also saves every displayed frame as PNG."""

    def __init__(self, scenario, cfg, size=(960, 720), frames_dir: Path | None = None, realtime: bool = False):
        from .render import FrameRenderer, RaySpec
        self.scenario, self.cfg, self.size = scenario, cfg, tuple(size)
        self.frames_dir = Path(frames_dir) if frames_dir else None
        self.realtime = realtime
        self.renderer = FrameRenderer(scenario, size=self.size, follow=True, rays=RaySpec.of(cfg.sensors))
        self.follow, self.zoom, self.paused, self.closed = True, 1.0, False, False
        self.curve: list[float] = []
        self.frames = 0
        self.last_paint = 0.0
        self.gen_started = 0.0
        self.screen = None

    # ------------------------------------------------------------ reporter hooks

    def on_run_start(self, cfg, out_dir, first_generation):
        import pygame
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        pygame.display.init()  # the display only: no audio device is opened
        try:
            self.screen = pygame.display.set_mode(self.size)
        except pygame.error as exc:
            raise UserError(f"--view could not open a window ({exc}); watch the run later with: "
                            "taichi-ads replay RUN_DIR --animate --out run.gif") from None
        pygame.display.set_caption(f"taichi-ads: {Path(out_dir).name}")
        if self.frames_dir:
            self.frames_dir.mkdir(parents=True, exist_ok=True)

    def on_generation_start(self, gen: Generation):
        self.gen_started = time.perf_counter()
        if self.realtime and not self.closed:
            gen.chunk_steps = max(1, int(round(1.0 / (MAX_FPS * self.cfg.episode.dt_s))))

    def on_chunk(self, gen: Generation, steps_done: int, cars_driving: int):
        if self.closed:
            return
        self._events()
        while self.paused and not self.closed:
            time.sleep(0.03)
            self._events()
        now = time.perf_counter()
        if now - self.last_paint >= 1.0 / MAX_FPS:
            self._paint(gen, steps_done, cars_driving)
        if self.realtime:
            ahead = steps_done * self.cfg.episode.dt_s - (time.perf_counter() - self.gen_started)
            if ahead > 0:
                time.sleep(ahead)

    def on_generation_end(self, gen: Generation):
        self.curve.append(float(gen.row["max_fitness"]))
        if not self.closed:  # the generation's last poses, so even a fast run shows each generation
            self._events()
            if not self.closed and time.perf_counter() - self.last_paint >= 1.0 / MAX_FPS:
                self._paint(gen, gen.row["sim_steps"], 0)

    def on_run_end(self, summary):
        self.close()

    # ------------------------------------------------------------ window

    def close(self) -> None:
        if self.screen is not None:
            import pygame
            pygame.display.quit()
            self.screen = None
        self.closed = True

    def _events(self) -> None:
        import pygame
        for ev in pygame.event.get():
            if ev.type == pygame.QUIT or (ev.type == pygame.KEYDOWN and ev.key == pygame.K_q):
                self.close()
                return
            if ev.type == pygame.KEYDOWN:
                if ev.key == pygame.K_SPACE:
                    self.paused = not self.paused
                elif ev.key == pygame.K_f:
                    self.follow = not self.follow
                elif ev.key in (pygame.K_PLUS, pygame.K_EQUALS, pygame.K_KP_PLUS):
                    self.zoom = min(self.zoom * 1.25, 8.0)
                elif ev.key in (pygame.K_MINUS, pygame.K_KP_MINUS):
                    self.zoom = max(self.zoom / 1.25, 0.125)

    def _paint(self, gen: Generation, steps_done: int, cars_driving: int) -> None:
        import pygame
        now = gen.sim.rollouts[0].poses_now()
        fitness = now["fitness"]
        order = np.lexsort((np.arange(len(fitness)), -fitness.astype(np.float64)))
        rank = np.empty(len(order), np.int32)
        rank[order] = np.arange(len(order))
        best = int(order[0])
        hud = {"generation": str(gen.index), "time": f"{steps_done * self.cfg.episode.dt_s:.1f} s",
               "driving": f"{cars_driving}/{len(fitness)}", "best fitness": f"{fitness[best]:.1f}",
               "keys": "space f + - q"}
        img = self.renderer.render(now["poses"], rank, now["end"], follow_car=best if self.follow else None,
                                   hud=hud, zoom=self.zoom)
        self._draw_curve(img)
        surface = pygame.image.frombytes(img.tobytes(), img.size, "RGB")
        self.screen.blit(surface, (0, 0))
        pygame.display.flip()
        if self.frames_dir:
            img.save(self.frames_dir / f"frame_{self.frames:06d}.png")
        self.frames += 1
        self.last_paint = time.perf_counter()

    def _draw_curve(self, img) -> None:
        """Max fitness per finished generation, a small chart in the bottom-right corner."""
        from .render import font
        w, h = CURVE_BOX
        x0, y0 = 10, img.height - h - 28
        d = ImageDraw.Draw(img)
        small = font(12)
        d.rectangle((x0, y0, x0 + w, y0 + h), fill=(255, 255, 255), outline=(90, 90, 90))
        d.text((x0 + 6, y0 + 3), "best fitness per generation", fill=(40, 40, 40), font=small)
        if len(self.curve) >= 1:
            c = np.asarray(self.curve)
            lo, hi = min(0.0, c.min()), max(c.max(), 1e-9)
            xs = x0 + 8 + (w - 16) * np.arange(len(c)) / max(1, len(c) - 1)
            ys = y0 + h - 8 - (h - 28) * (c - lo) / (hi - lo)
            pts = list(zip(xs.tolist(), ys.tolist()))
            if len(pts) > 1:
                d.line(pts, fill=(200, 40, 40), width=2)
            d.ellipse((pts[-1][0] - 3, pts[-1][1] - 3, pts[-1][0] + 3, pts[-1][1] + 3), fill=(200, 40, 40))
            d.text((x0 + w - 40, y0 + 3), f"{c[-1]:.0f}", fill=(200, 40, 40), font=small)
