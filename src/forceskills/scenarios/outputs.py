"""The output options of ``forceskills run``, checked before the run starts.

A run of a MuJoCo scenario takes many seconds; an output that cannot be written
must say so at once, in one line, not with a traceback after the run
(``--plot x.jpgx``, ``--report DIR/``) or by silently dropping the video.
:func:`check_outputs` raises :class:`~forceskills.errors.ConfigError` (the CLI
turns it into ``forceskills: error: ...``, exit 2) when:

* a path is a directory, its directory does not exist or is not writable, or
  the file exists and is not writable;
* the extension is not one the writer knows: ``--report`` ``.json``, ``--log``
  ``.npz``, ``--plot`` the formats of matplotlib, ``--video`` the containers of
  imageio-ffmpeg;
* the extra is missing: matplotlib for ``--plot``; imageio and imageio-ffmpeg
  (with its ffmpeg binary) for ``--video``;
* ``--video`` cannot render offscreen: ``MUJOCO_GL`` is not a backend MuJoCo
  knows, or (unset or ``glfw``) there is no display, or a probe that renders one
  frame in a child process fails (a GL failure may abort a process, so it is
  never tried in this one);
* ``--viewer`` has no usable display: no ``DISPLAY``/``WAYLAND_DISPLAY``, or a
  child process cannot open a GLFW window.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from typing import Callable

from forceskills.errors import ConfigError
from forceskills.output_paths import check_path

#: the containers imageio-ffmpeg writes with its default codec (libx264)
VIDEO_EXTENSIONS = (".mp4", ".mkv", ".mov", ".avi")
#: MUJOCO_GL values of the MuJoCo Python bindings on Linux (an empty value is GLFW)
MUJOCO_GL_LINUX = ("", "glfw", "egl", "osmesa", "glx", "enable", "enabled", "on", "true", "1")
PROBE_TIMEOUT_S = 10.0

_RENDER_PROBE = ("import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco/>'); "
                 "r = mujoco.Renderer(m, 16, 16); r.update_scene(mujoco.MjData(m)); r.render(); r.close()")
_WINDOW_PROBE = ("import glfw, sys\nif not glfw.init(): sys.exit('GLFW cannot start (no usable display)')\n"
                 "glfw.window_hint(glfw.VISIBLE, 0)\nw = glfw.create_window(16, 16, 'probe', None, None)\n"
                 "sys.exit(0 if w else 'GLFW cannot open a window')")


def _have(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def plot_extensions() -> tuple[str, ...]:
    """The file formats matplotlib writes (ConfigError without matplotlib)."""
    if not _have("matplotlib"):
        raise ConfigError("--plot needs matplotlib: pip install 'forceskills[plot]'")
    from matplotlib.backend_bases import FigureCanvasBase

    # .pgf is LaTeX source that matplotlib compiles with xelatex to lay out the text: a run would end
    # in "'xelatex' not found" after the simulation
    return tuple(sorted(f".{e}" for e in FigureCanvasBase.get_supported_filetypes() if e != "pgf"))


def _probe(code: str, what: str) -> None:
    """Run ``code`` in a child Python; ConfigError with its last line when it fails."""
    try:
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=PROBE_TIMEOUT_S, env=os.environ.copy())
    except subprocess.TimeoutExpired:
        raise ConfigError(f"{what}: the probe did not finish in {PROBE_TIMEOUT_S:g} s") from None
    if done.returncode != 0:
        lines = [ln for ln in (done.stderr or "").strip().splitlines() if ln.strip()]
        why = lines[-1].strip() if lines else f"exit code {done.returncode}"
        raise ConfigError(f"{what}: {why}")


def check_video_rendering(probe: Callable[[str, str], None] = _probe) -> None:
    """ConfigError unless MuJoCo can render offscreen here (``MUJOCO_GL``, a display, one probe frame)."""
    raw = os.environ.get("MUJOCO_GL")
    gl = (raw or "").strip().lower()
    shown = f"MUJOCO_GL={raw}" if raw is not None else "MUJOCO_GL is unset"
    hint = "set MUJOCO_GL=egl (or osmesa) before starting forceskills"
    if sys.platform.startswith("linux"):
        if gl not in MUJOCO_GL_LINUX:
            raise ConfigError(f"--video: {shown} is not a MuJoCo rendering backend; {hint}")
        if gl in ("", "glfw", "enable", "enabled", "on", "true", "1") and not _display():
            raise ConfigError(f"--video: no display for GLFW ({shown}, DISPLAY is not set); {hint}")
    probe(_RENDER_PROBE, f"--video: MuJoCo cannot render offscreen here ({shown}); {hint}. The probe said")


def check_viewer_display(probe: Callable[[str, str], None] = _probe) -> None:
    """ConfigError unless a GLFW window can be opened here (the MuJoCo viewer's)."""
    if sys.platform.startswith("linux") and not _display():
        raise ConfigError("--viewer needs a display (DISPLAY is not set); use --video FILE.mp4 instead")
    if not _have("glfw"):
        raise ConfigError("--viewer needs the glfw package (a dependency of mujoco): pip install glfw")
    probe(_WINDOW_PROBE, "--viewer: no usable display; use --video FILE.mp4 instead. The probe said")


def _display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def check_video_extras() -> None:
    if not (_have("imageio") and _have("imageio_ffmpeg")):
        raise ConfigError("--video needs imageio and imageio-ffmpeg: pip install 'forceskills[video]'")
    import imageio_ffmpeg

    try:
        imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as exc:
        raise ConfigError(f"--video: imageio-ffmpeg has no ffmpeg binary here ({exc})") from None


def check_outputs(report: str | None = None, log: str | None = None, plot: str | None = None,
                  video: str | None = None, viewer: bool = False, renders: bool = True,
                  scenario: str = "", series: bool = True) -> None:
    """Every check of the module, in the order a user fixes them; ConfigError on the first failure."""
    if (video or viewer) and not renders:
        raise ConfigError(f"scenario '{scenario}' has no renderer: --video and --viewer need a MuJoCo "
                          "scenario")
    if plot is not None and not series:
        raise ConfigError(f"--plot: scenario '{scenario}' records no time series to draw (its report and "
                          "summary have its figures)")
    # the extensions are disjoint, so two outputs never name the same file
    for flag, path, exts in (("--report", report, (".json",)), ("--log", log, (".npz",)),
                             ("--plot", plot, None), ("--video", video, VIDEO_EXTENSIONS)):
        if path is not None:
            check_path(flag, path, exts if exts is not None else plot_extensions())
    if video:
        check_video_extras()
        check_video_rendering()
    if viewer:
        check_viewer_display()


__all__ = ["VIDEO_EXTENSIONS", "check_outputs", "check_path", "check_video_extras", "check_video_rendering",
           "check_viewer_display", "plot_extensions"]
