"""Frames to files: a streaming GIF writer on one fixed palette (Pillow) and an MP4 writer
(imageio-ffmpeg, imported only when asked for). Never imports Taichi.
"""

from __future__ import annotations

from pathlib import Path

from PIL import GifImagePlugin, Image, ImageChops

from ..errors import ConfigError

from .render import gif_palette

MAX_FPS = {".gif": 50, ".mp4": 60}  # GIF delays count centiseconds; below 2 cs viewers slow it to 10
FORMATS = tuple(MAX_FPS)
# ---------------------------------------------------------------- writers


class GifWriter:
    """Streams frames into a GIF on the fixed palette: each frame is written when the next one
    differs (identical frames, such as a title card or the hold, become one longer frame), as the
    rectangle that changed. Memory stays at two frames, where Image.save(append_images=...) keeps
    every frame (0.7 MB each at 960x720) until the end."""

    def __init__(self, path: Path, size: tuple[int, int], fps: float):
        self.fp = open(path, "wb")
        self.fps = fps
        self.frames = 0  # frames added (at fps)
        self.stored = 0  # frames written after merging repeats
        self._pending: Image.Image | None = None
        self._pending_cs = 0
        self._written: Image.Image | None = None

    def _cs(self, k: int) -> int:
        return round(k * 100.0 / self.fps)  # frame k's start [cs]: rounding never drifts

    def add(self, frame: Image.Image) -> None:
        q = frame.quantize(palette=gif_palette(), dither=Image.Dither.NONE)
        dur = self._cs(self.frames + 1) - self._cs(self.frames)
        self.frames += 1
        if self._pending is not None and ImageChops.subtract_modulo(q, self._pending).getbbox() is None:
            self._pending_cs += dur
            return
        self._flush()
        self._pending, self._pending_cs = q, dur

    def _flush(self) -> None:
        im = self._pending
        if im is None:
            return
        if self._written is None:
            header, _ = GifImagePlugin.getheader(im.copy(), None, {"loop": 0})
            for part in header:
                self.fp.write(part)
            bbox = (0, 0, *im.size)
        else:
            bbox = ImageChops.subtract_modulo(im, self._written).getbbox() or (0, 0, 1, 1)
        part = im if bbox == (0, 0, *im.size) else im.crop(bbox)
        for chunk in GifImagePlugin.getdata(part, offset=bbox[:2], duration=10 * self._pending_cs):
            self.fp.write(chunk)
        self.stored += 1
        self._written, self._pending = im, None

    def close(self) -> None:
        self._flush()
        self.fp.write(b";")
        self.fp.close()

    def abort(self) -> None:
        self.fp.close()


class Mp4Writer:
    """Streams RGB frames to ffmpeg's libx264 (imageio-ffmpeg's bundled binary), yuv420p."""

    def __init__(self, path: Path, size: tuple[int, int], fps: float):
        import imageio_ffmpeg

        self.frames = 0
        self.stored = 0
        self._gen = imageio_ffmpeg.write_frames(
            str(path),
            size,
            fps=fps,
            codec="libx264",
            pix_fmt_out="yuv420p",
            macro_block_size=2,
            quality=6,
            ffmpeg_log_level="error",
            output_params=["-preset", "veryfast"],
        )
        self._gen.send(None)

    def add(self, frame: Image.Image) -> None:
        self._gen.send(frame.tobytes())
        self.frames += 1
        self.stored += 1

    def close(self) -> None:
        self._gen.close()

    abort = close


def writer_for(out: Path):
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise ConfigError(
            f"unsupported extension {out.suffix or '(none)'!r}; allowed: {', '.join(FORMATS)}", file=str(out)
        )
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ConfigError("MP4 needs imageio-ffmpeg: pip install imageio-ffmpeg", key="--out") from None
        return Mp4Writer
    return GifWriter
