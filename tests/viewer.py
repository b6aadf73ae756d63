"""Open a ``.rrd`` recording in the real rerun viewer, headless, and screenshot it.

A test helper: :func:`screenshot` starts the viewer that ships with rerun-sdk in its
``--headless`` mode (no window, no X server: egui renders offscreen through wgpu), opens
the recording over the viewer's control API (`rerun.experimental.ViewerClient`), waits
until it has loaded and drawn, and saves what the viewer shows as a PNG. It returns what the
viewer reports about the views it shows, so a test can check both the picture and the
views' own error reports. :func:`is_blank` tells a black or empty capture from a drawn one.

Without a GPU the viewer needs Mesa's software Vulkan driver, lavapipe, and the Vulkan
loader: Debian's ``mesa-vulkan-drivers`` and ``libvulkan1``. When either is missing,
:func:`screenshot` raises :class:`ViewerUnavailable` naming the package; it never skips.

The viewer runs with

- lavapipe pinned (``VK_ICD_FILENAMES``) unless the caller's environment names a Vulkan
  driver itself, so a machine with a GPU draws the same pictures as CI;
- ``WGPU_BACKEND=vulkan``: wgpu's OpenGL fallback cannot draw rerun's views (no R32Float
  render target) and panics with "Failed to get render context";
- private ``XDG_*`` directories (nothing read from or written to ``~/.local/share/rerun``:
  no remembered layout or settings, analytics off) and a private ``XDG_RUNTIME_DIR``;
- ``RUST_LOG`` at warnings, without the two "software rasterizer" warnings that every
  lavapipe start logs: the viewer shows warnings as toasts over the views too.
"""

from __future__ import annotations

import ctypes
import glob
import hashlib
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from rerun.experimental import View, ViewerClient, ViewerState, ViewReport

__all__ = ["Capture", "ViewerUnavailable", "blank_share", "is_blank", "screenshot"]

#: Where the Vulkan loader looks for drivers when no ``VK_*`` variable names one.
ICD_DIRS = ("/usr/share/vulkan/icd.d", "/usr/local/share/vulkan/icd.d", "/etc/vulkan/icd.d")
#: What Debian's mesa-vulkan-drivers installs for lavapipe (``lvp_icd.x86_64.json`` on
#: amd64, ``lvp_icd.aarch64.json`` on arm64, ...).
LAVAPIPE_GLOB = "lvp_icd*.json"
#: Warnings and errors, except the two that every software-rendered start logs.
RUST_LOG = "warn,egui_wgpu=error,re_renderer::context=error"

#: A colour channel must differ from the dominant colour by more than this (of 255) for a
#: pixel to count as drawn: antialiased edges of the dark theme's panel borders stay below.
DRAWN_STEP = 16
#: Calibrated on 1600x1000 and 1920x1080 captures of rerun 0.41 under lavapipe (share of
#: pixels drawn, :func:`blank_share`): a black window (the native viewer under Xvfb with
#: the Composite extension on, grabbed from the X root) 0.000; the viewer with nothing open
#: (menu bar, empty sources panel, welcome text) 0.03-0.05; `stickslip solve`'s recording
#: (8 views, grey curves on the dark theme) 0.079; a `stickslip compare` recording of two
#: engines (104 views) 0.158, and 0.12-0.16 while its plots were still loading. So the
#: pixels cannot tell "nothing open" from a sparse layout (0.05 against 0.08), but they
#: tell black from anything the viewer draws by a wide margin: blank is below 0.01. That
#: a recording is open and laid out is for `Capture.views` to say.
BLANK_SHARE = 0.01


class ViewerUnavailable(RuntimeError):
    """The rerun viewer cannot start here: a graphics driver or the viewer is missing."""


@dataclass(frozen=True)
class Capture:
    """What :func:`screenshot` saw.

    Attributes
    ----------
    png : Path
        The saved screenshot.
    state : rerun.experimental.ViewerState
        The viewer's own report at the time of the screenshot: ``state.views`` lists every
        view of the blueprint it shows (``name``, ``view_class``, ``origin``, ``visible``,
        ``reports``), ``state.recordings`` the open recording with its timelines.
    store_id : str
        The recording's store id in the viewer.
    seconds : float
        Wall time from starting the viewer to the saved PNG.
    frames : int
        How many screenshots were taken until the picture stopped changing.
    """

    png: Path
    state: ViewerState
    store_id: str
    seconds: float
    frames: int

    @property
    def views(self) -> list[View]:
        """Every view of the shown blueprint, as the viewer reports it."""
        return list(self.state.views)

    @property
    def reports(self) -> list[tuple[str, ViewReport]]:
        """``(view name, report)`` for every warning or error a view reported; empty when
        every view visualized its data."""
        return [(v.name, r) for v in self.state.views for r in v.reports]


def _viewer_executable() -> Path:
    """The rerun binary that rerun-sdk ships (the `rerun` script is a shim around it)."""
    try:
        import rerun_cli
    except ImportError as err:
        raise ViewerUnavailable("rerun-sdk's viewer is missing: pip install rerun-sdk") from err
    exe = Path(rerun_cli.__file__).with_name("rerun")
    if exe.is_file():
        return exe
    found = shutil.which("rerun")
    if found is None:
        raise ViewerUnavailable(f"no rerun viewer binary at {exe} nor on PATH")
    return Path(found)


def vulkan_env() -> dict[str, str]:
    """The ``VK_ICD_FILENAMES`` that pins lavapipe, or nothing when the caller names a
    driver; raises :class:`ViewerUnavailable` naming the Debian package that is missing."""
    try:
        ctypes.CDLL("libvulkan.so.1")
    except OSError as err:
        raise ViewerUnavailable(
            "the Vulkan loader libvulkan.so.1 is missing: the headless rerun viewer renders "
            "through Vulkan; install Debian's libvulkan1 (apt-get install libvulkan1)"
        ) from err
    for var in ("VK_DRIVER_FILES", "VK_ICD_FILENAMES"):
        named = [p for p in os.environ.get(var, "").split(os.pathsep) if p]
        if named:
            missing = [p for p in named if not Path(p).is_file()]
            if missing:
                raise ViewerUnavailable(f"{var} names Vulkan drivers that do not exist: {missing}")
            return {}
    dirs = [*ICD_DIRS]
    data_dirs = os.environ.get("XDG_DATA_DIRS", "")
    dirs += [str(Path(d) / "vulkan" / "icd.d") for d in data_dirs.split(os.pathsep) if d]
    for d in dict.fromkeys(dirs):
        for icd in sorted(glob.glob(str(Path(d) / LAVAPIPE_GLOB))):
            try:
                library = json.loads(Path(icd).read_text())["ICD"]["library_path"]
            except (OSError, ValueError, KeyError, TypeError):
                continue
            if not Path(library).is_absolute() or Path(library).is_file():
                return {"VK_ICD_FILENAMES": icd}
    raise ViewerUnavailable(
        f"no lavapipe Vulkan driver ({LAVAPIPE_GLOB} in {', '.join(ICD_DIRS)}): the headless "
        "rerun viewer needs Mesa's software Vulkan driver without a GPU; install Debian's "
        "mesa-vulkan-drivers (apt-get install mesa-vulkan-drivers libvulkan1)"
    )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _tail(log: Path, n: int = 4000) -> str:
    """The end of the viewer's log, without its colour codes."""
    try:
        return re.sub(r"\x1b\[[0-9;]*m", "", log.read_text(errors="replace"))[-n:]
    except OSError:
        return ""


def _connect(proc: subprocess.Popen[bytes], port: int, log: Path, deadline: float) -> ViewerClient:
    """A client of the viewer at ``port`` once it answers; a clear error if it died."""
    from rerun.experimental import ViewerClient

    url = f"rerun+http://127.0.0.1:{port}/proxy"
    while True:
        if proc.poll() is not None:
            text = _tail(log)
            hint = ""
            if "graphics adapter" in text or "render context" in text:
                hint = (
                    " -- no usable Vulkan driver: install Debian's mesa-vulkan-drivers "
                    "and libvulkan1"
                )
            raise ViewerUnavailable(
                f"the rerun viewer exited with code {proc.returncode}{hint}; its log:\n{text}"
            )
        try:
            client = ViewerClient.connect(url)
            client.get_state()
            return client
        except (ConnectionError, RuntimeError, OSError) as err:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no rerun viewer answered at {url}:\n{_tail(log)}") from err
            time.sleep(0.05)


def _stop(proc: subprocess.Popen[bytes]) -> None:
    """End the viewer's process group (the shim, if any, and the viewer)."""
    for sig, wait in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass
        try:
            proc.wait(wait)
            return
        except subprocess.TimeoutExpired:
            continue


def screenshot(
    rrd_path: str | os.PathLike[str],
    png_path: str | os.PathLike[str],
    *,
    width: int = 1600,
    height: int = 1000,
    time_s: float | None = None,
    settle_s: float = 0.0,
    stable: int = 2,
    interval_s: float = 0.2,
    timeout_s: float = 90.0,
) -> Capture:
    """Open ``rrd_path`` in the real rerun viewer, headless, and save a screenshot.

    The viewer loads the file through its catalog: ``open`` returns with the chunk index,
    and the views fetch their chunks afterwards, drawing a loading indicator meanwhile, so
    ``get_state().loading`` going empty is not yet "drawn". Once it is empty the time cursor
    is paused (so playback does not move the picture), and screenshots are taken until
    ``stable`` successive ones are byte-identical to the one before: loading indicators
    animate and views change as chunks arrive, so an unchanged picture is the readiness
    signal. On 2 cores under lavapipe one 1600x1000 frame takes 0.6-1.4 s, and a
    two-engine `stickslip compare` recording is saved 3.3 s after the start (5.2 s with
    both cores busy elsewhere). Pictures of one recording may differ between runs in
    details such as a table's column widths: compare views and reports, not PNG bytes.

    Parameters
    ----------
    rrd_path : path-like
        The recording (its default blueprint, if it has one, lays the views out).
    png_path : path-like
        Where to write the PNG; its folder must exist. Written on success, and with the
        last frame when the picture did not settle in time.
    width, height : int
        Size of the viewer's offscreen window, in logical points (= pixels here).
    time_s : float, optional
        Where to pause the time cursor, in seconds on the recording's duration timeline
        (the raw value on a sequence timeline). Default: the timeline's end, where the
        viewer's own playback stops.
    settle_s : float
        Extra wait after loading before the first screenshot; not needed for readiness.
    stable : int
        How many successive screenshots must equal their predecessor.
    interval_s : float
        Pause between screenshots.
    timeout_s : float
        Give up (``TimeoutError``) when the viewer has not answered, loaded or settled
        within this many seconds.

    Returns
    -------
    Capture
        The PNG's path, the viewer's state at the screenshot (views, their names and
        reports), the store id, the wall time and the number of frames taken.

    Raises
    ------
    ViewerUnavailable
        No lavapipe Vulkan driver or loader (naming the Debian package), or the viewer
        exited on start (its log attached).
    TimeoutError
        The viewer did not answer, load or settle within ``timeout_s``.
    FileNotFoundError
        ``rrd_path`` does not exist.
    """
    rrd = Path(rrd_path).resolve()
    png = Path(png_path)
    if not rrd.is_file():
        raise FileNotFoundError(rrd)
    if stable < 1:
        raise ValueError("stable must be at least 1")
    env_vk = vulkan_env()
    exe = _viewer_executable()
    start = time.monotonic()
    deadline = start + timeout_s
    with tempfile.TemporaryDirectory(prefix="rerun-viewer-") as tmp:
        home = Path(tmp)
        runtime = home / "runtime"
        runtime.mkdir(mode=0o700)
        env = {
            **os.environ,
            **env_vk,
            "WGPU_BACKEND": "vulkan",
            "RUST_LOG": RUST_LOG,
            "RERUN_APP_ONLY": "true",  # what rerun's own spawn sets: no first-run banner
            "XDG_CONFIG_HOME": str(home / "config"),
            "XDG_DATA_HOME": str(home / "data"),
            "XDG_CACHE_HOME": str(home / "cache"),
            "XDG_RUNTIME_DIR": str(runtime),
        }
        subprocess.run([str(exe), "analytics", "disable"], env=env, capture_output=True, timeout=30)
        log = home / "viewer.log"
        port = _free_port()
        # --expect-data-soon, as rerun's own spawn passes it: no "Listening on ..." toast.
        args = [str(exe), "--headless", "--bind", "127.0.0.1", "--port", str(port),
                "--window-size", f"{width}x{height}", "--hide-welcome-screen",
                "--expect-data-soon"]  # fmt: skip
        with log.open("wb") as out:
            proc = subprocess.Popen(
                args, env=env, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
                start_new_session=True,  # its own process group, ended as one by _stop
            )  # fmt: skip
        try:
            viewer = _connect(proc, port, log, deadline)
            opened = viewer.open(str(rrd))
            if not opened.store_ids:
                raise RuntimeError(f"the viewer opened no recording from {rrd}:\n{_tail(log)}")
            store_id = opened.store_ids[0]
            while True:  # the chunk index is in: the recording and its timelines are known
                state = viewer.get_state()
                rec = next((r for r in state.recordings if r.store_id == store_id), None)
                if not state.loading and rec is not None and rec.timelines:
                    break
                if time.monotonic() > deadline:
                    raise TimeoutError(f"{rrd} still loading after {timeout_s} s: {state.loading}")
                time.sleep(0.1)
            timeline = next((t for t in rec.timelines if t.name == rec.current_timeline),
                            rec.timelines[0])  # fmt: skip
            _pause(viewer, timeline.name, timeline.time_type, timeline.end, time_s, store_id)
            if settle_s > 0:
                time.sleep(settle_s)
            frames, same, last, shot = 0, 0, b"", b""
            while same < stable:
                if time.monotonic() > deadline:
                    png.write_bytes(shot)  # the last frame, to look at
                    raise TimeoutError(f"the viewer's picture of {rrd} kept changing "
                                       f"({frames} screenshots in {timeout_s} s); the last "
                                       f"one is in {png}")  # fmt: skip
                if frames:
                    time.sleep(interval_s)
                shot = viewer.take_screenshot()
                frames += 1
                digest = hashlib.sha256(shot).digest()
                same = same + 1 if digest == last else 0
                last = digest
            state = viewer.get_state()
        finally:
            _stop(proc)
    if shot[:8] != b"\x89PNG\r\n\x1a\n":
        raise RuntimeError("the viewer's screenshot is not a PNG")
    png.write_bytes(shot)
    return Capture(png, state, store_id, time.monotonic() - start, frames)


def _pause(
    viewer: ViewerClient,
    timeline: str,
    time_type: str,
    end: int | None,
    time_s: float | None,
    store_id: str,
) -> None:
    """Pause the time cursor of ``store_id`` at ``time_s`` (default: the timeline's end)."""
    if time_s is None and end is None:
        viewer.set_time(timeline, play_state="paused", recording=store_id)
    elif time_type == "duration":
        at = np.timedelta64(end, "ns") if time_s is None else time_s
        viewer.set_time(timeline, duration=at, play_state="paused", recording=store_id)
    elif time_type == "timestamp":
        stamp = np.datetime64(end, "ns") if time_s is None else time_s
        viewer.set_time(timeline, timestamp=stamp, play_state="paused", recording=store_id)
    else:
        seq = int(end if time_s is None else time_s)  # type: ignore[arg-type]
        viewer.set_time(timeline, sequence=seq, play_state="paused", recording=store_id)


def blank_share(png_path: str | os.PathLike[str]) -> float:
    """Share of the pixels of a PNG that differ from its dominant colour by more than
    ``DRAWN_STEP`` (of 255) in some channel: 0 for a uniform (black) capture."""
    import matplotlib.image as mpimg

    img = np.asarray(mpimg.imread(Path(png_path)))
    if img.ndim == 2:
        img = img[..., None]
    rgb = img[..., :3]
    if rgb.dtype.kind == "f":  # matplotlib reads PNGs as floats in [0, 1]
        rgb = np.round(rgb * 255)
    pixels = rgb.reshape(-1, rgb.shape[-1]).astype(np.int32)
    packed = np.zeros(len(pixels), dtype=np.int32)
    for channel in range(pixels.shape[1]):
        packed = packed << 8 | pixels[:, channel]
    colours, counts = np.unique(packed, return_counts=True)
    dominant = pixels[np.flatnonzero(packed == colours[counts.argmax()])[0]]
    return float(np.mean(np.abs(pixels - dominant).max(axis=1) > DRAWN_STEP))


def is_blank(png_path: str | os.PathLike[str], *, threshold: float = BLANK_SHARE) -> bool:
    """Whether a screenshot shows nothing: black, or one colour nearly everywhere (see
    ``BLANK_SHARE`` for the calibration).

    Any drawn viewer is not blank, even one with nothing open, and it does not tell a
    layout whose plots are still loading from a finished one (their frames, axes and titles
    are drawn either way): :func:`screenshot` waits for that, and ``Capture.views`` says
    what is laid out.

    Parameters
    ----------
    png_path : path-like
        The PNG.
    threshold : float
        Highest share of drawn pixels (:func:`blank_share`) that still counts as blank.
    """
    return blank_share(png_path) < threshold
