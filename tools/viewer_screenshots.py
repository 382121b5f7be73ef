"""Screenshots of a recording in the real Rerun viewer, headless, and its views' error reports.

    python tools/viewer_screenshots.py demo.rrd --steps 1,150,400 --size 1600x1000 --out shots/
    python tools/viewer_screenshots.py c360.rrd --steps 50 --views     # also one PNG per view
    python tools/viewer_screenshots.py --check                          # can the viewer run here?

It starts the viewer that ships with rerun-sdk (``rerun --headless --window-size WxH``) on a
free port, opens the recording with ``rerun.experimental.ViewerClient``, and for each step:
moves the time cursor (timeline ``--timeline``, default ``step``), waits until two successive
screenshots are identical (the viewer fetches chunks on demand, so the first frames after a
seek can be incomplete), writes ``<out>/<name>_step<N>.png`` (``--name``, default the
recording's stem), then reads every view's reports. Views inside tabs are only drawn (and
only report) while their tab is active, so each tab of every tab container is brought to the
front in turn (through the viewer's blueprint, restored afterwards) and checked too.

Exit status: 0 when no view reported an error at any step; 1 when some did (each one is
printed as ``step N: view 'NAME' (CLASS, ORIGIN): SUMMARY``); 2 for bad arguments (a missing
file, a step outside the recording's timeline, an existing PNG without ``--force``); 3 when
the viewer cannot run here (no Vulkan adapter: see below); 4 when it stopped answering during
the run (a ViewerClient call timed out or failed). Warnings are printed, not fatal.

One-time set-up (Debian/Ubuntu, no GPU): the viewer renders with wgpu on Vulkan; Mesa's
software rasterizer (lavapipe, llvmpipe) is enough::

    apt-get update && apt-get install -y mesa-vulkan-drivers     # about 20 s, 16 MB

rerun-sdk 0.41.0 is in the project's venv (``.venv/bin/rerun``); ``--rerun PATH`` picks
another viewer binary. With a GPU and its Vulkan driver nothing else is needed.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

EXIT_OK, EXIT_VIEW_ERRORS, EXIT_USAGE, EXIT_NO_VIEWER, EXIT_VIEWER_FAILED = 0, 1, 2, 3, 4
STARTUP_TIMEOUT_S = 60.0  #: the viewer's gRPC server answers within ~1 s on a loaded 2-core VM
LOAD_TIMEOUT_S = 60.0
MAX_SETTLE_SHOTS = 12  #: screenshots per step at most while waiting for a stable frame
SCREENSHOT_TRIES = 3  #: a screenshot that times out (15 s) is asked for again, this often in all
NO_ADAPTER_HINT = (
    "no Vulkan adapter: install a driver, e.g. `apt-get install -y mesa-vulkan-drivers` (software rendering)"
)


class ViewerUnavailable(RuntimeError):
    """The headless viewer could not be started here (no graphics adapter, no binary...)."""


@dataclass(frozen=True)
class Report:
    """One error or warning a view reported at a step."""

    step: int
    view: str
    view_class: str
    origin: str
    severity: str
    summary: str

    def __str__(self) -> str:
        return f"step {self.step}: view {self.view!r} ({self.view_class}, {self.origin}): {self.summary}"


def parse_size(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(text))
    if not m or not (200 <= int(m[1]) <= 8192 and 200 <= int(m[2]) <= 8192):
        raise ValueError(f"--size must be WIDTHxHEIGHT in 200..8192 logical points, e.g. 1600x1000; got {text!r}")
    return int(m[1]), int(m[2])


def parse_steps(text: str) -> list[int]:
    try:
        steps = [int(s) for s in str(text).split(",") if s.strip()]
    except ValueError:
        raise ValueError(f"--steps must be comma-separated integers, e.g. 1,150,400; got {text!r}") from None
    if not steps:
        raise ValueError(f"--steps is empty: {text!r}")
    return steps


def find_rerun(path: str | None = None) -> str:
    """The viewer binary: ``path``; else rerun-sdk's own binary (``rerun_cli/rerun``, not its
    Python launcher), the ``rerun`` beside this Python, or on PATH."""
    cands = [path] if path else []
    if not path:
        import importlib.util

        spec = importlib.util.find_spec("rerun_cli")
        if spec and spec.submodule_search_locations:
            cands.append(str(Path(next(iter(spec.submodule_search_locations)), "rerun")))
        cands += [str(Path(sys.executable).with_name("rerun")), shutil.which("rerun")]
    for c in cands:
        if c and os.path.isfile(c) and os.access(c, os.X_OK):
            return c
    raise ViewerUnavailable(f"no rerun viewer binary found ({path or 'rerun beside ' + sys.executable})")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _die_with_parent() -> None:
    """In the child before exec (Linux): SIGTERM when this tool dies, even by SIGKILL."""
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG = 1


def _end_group(proc: subprocess.Popen) -> None:
    """SIGTERM to the viewer's process group (the launcher and the binary), SIGKILL after 10 s."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
        try:
            proc.wait(10)
            # The launcher may exit before its child: wait until the group is empty.
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                os.killpg(proc.pid, 0)
                time.sleep(0.1)
        except ProcessLookupError:
            return
        except subprocess.TimeoutExpired:
            pass


@contextlib.contextmanager
def headless_viewer(size: tuple[int, int], *, rerun: str | None = None, log_path: str | None = None):
    """A headless viewer of ``size`` (logical points) on a free port; yields a ViewerClient.
    Raises :class:`ViewerUnavailable` when it does not come up. The process is ended on exit."""
    import rerun.experimental as rre

    exe = find_rerun(rerun)
    port = _free_port()
    with tempfile.TemporaryDirectory(prefix="hsr-viewer-") as tmp:
        os.chmod(tmp, 0o700)
        log = Path(log_path) if log_path else Path(tmp, "viewer.log")
        # XDG_RUNTIME_DIR: winit/wgpu complain on every start without one (containers, CI).
        env = dict(os.environ, XDG_RUNTIME_DIR=os.environ.get("XDG_RUNTIME_DIR") or tmp, RERUN_ANALYTICS="0")
        with open(log, "wb") as out:
            proc = subprocess.Popen(
                [
                    exe,
                    "--headless",
                    "--window-size",
                    f"{size[0]}x{size[1]}",
                    "--port",
                    str(port),
                    "--hide-welcome-screen",
                    "--memory-limit",
                    "2GiB",
                ],
                stdout=out,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env=env,
                # `rerun` in a venv is a Python launcher that runs the real binary as its child:
                # a group of their own, so that both are ended (a leftover headless viewer keeps
                # rendering and eats a core).
                start_new_session=True,
                preexec_fn=_die_with_parent,
            )
        try:
            client = None
            deadline = time.monotonic() + STARTUP_TIMEOUT_S
            while client is None:
                if proc.poll() is not None:
                    text = log.read_text(errors="replace")
                    why = NO_ADAPTER_HINT if re.search(r"adapter|vulkan", text, re.I) else "see its log"
                    tail = "\n".join(text.strip().splitlines()[-6:])
                    raise ViewerUnavailable(f"the viewer exited with status {proc.returncode}: {why}\n{tail}")
                if time.monotonic() > deadline:
                    raise ViewerUnavailable(f"the viewer did not answer within {STARTUP_TIMEOUT_S:.0f} s")
                try:
                    c = rre.ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
                    c.get_state()
                    client = c
                except Exception:
                    time.sleep(0.3)
            yield client
        finally:
            _end_group(proc)


def _open(client, rrd: Path, timeline: str):
    """Open ``rrd``; wait for its load; return its Recording (with the timeline's range)."""
    res = client.open(str(rrd))
    if not res.store_ids:
        raise ValueError(f"the viewer found no recording in {rrd}")
    deadline = time.monotonic() + LOAD_TIMEOUT_S
    while True:
        st = client.get_state()
        rec = next((r for r in st.recordings if r.store_id == res.store_ids[0]), None)
        tl = next((t for t in (rec.timelines if rec else ()) if t.name == timeline), None)
        if not st.loading and tl is not None and tl.end is not None:
            return rec, tl
        if time.monotonic() > deadline:
            names = sorted(t.name for t in rec.timelines) if rec else []
            raise ValueError(f"{rrd}: timeline {timeline!r} never appeared (timelines: {names})")
        time.sleep(0.2)


def _screenshot(client, view_id=None, max_size: int | None = None) -> bytes:
    """``take_screenshot``, tried again on a timeout: each call waits at most 15 s for a painted
    frame, which a software rasterizer on a loaded machine can miss once."""
    for attempt in range(SCREENSHOT_TRIES):
        try:
            return client.take_screenshot(view_id, max_size=max_size)
        except TimeoutError:
            if attempt == SCREENSHOT_TRIES - 1:
                raise
    raise AssertionError("unreachable")


def _settled_screenshot(client, view_id=None, max_size: int | None = None) -> bytes:
    """Screenshots until two successive ones are identical (or MAX_SETTLE_SHOTS): the viewer
    loads chunks lazily and lays plots out over a few frames."""
    prev = None
    for _ in range(MAX_SETTLE_SHOTS):
        png = _screenshot(client, view_id, max_size)
        h = hashlib.sha1(png).digest()
        if h == prev:
            return png
        prev = h
    print(f"warning: the frame did not settle in {MAX_SETTLE_SHOTS} screenshots (kept the last)", file=sys.stderr)
    return png


def _tab_containers(bp: dict) -> list[tuple[str, list[str]]]:
    """(container path, its view/container children) of every Tabs container with >1 child."""
    out = []
    for path, archetypes in bp.items():
        c = archetypes.get("ContainerBlueprint") if isinstance(archetypes, dict) else None
        if not c or c.get("container_kind") != "Tabs":
            continue
        children = c.get("contents") or []
        children = [children] if isinstance(children, str) else list(children)  # one child: a string
        if len(children) > 1:
            out.append((path, children))
    return out


def _reports(state, step: int, shown: set[str]) -> list[Report]:
    """The reports of the views in ``shown`` (their reports are fresh: they were just drawn)."""
    out = []
    for v in state.views:
        if v.view_id not in shown:
            continue
        for r in v.reports:
            out.append(Report(step, v.name, v.view_class, v.origin, r.severity, r.summary))
    return out


def _shown_views(client, views) -> set[str]:
    """The views the viewer is drawing now (a view in an inactive tab is not found)."""
    shown = set()
    for v in views:
        try:
            client.take_screenshot(v.view_id, max_size=64)
            shown.add(v.view_id)
        except Exception:
            pass
    return shown


def _slug(name: str, view_id: str) -> str:
    """A view's name as a file name part."""
    return re.sub(r"[^A-Za-z0-9]+", "-", name).strip("-").lower() or view_id[:8]


def _check_hidden_tabs(client, sid, base_bp: dict, tabs, step: int, checked: set[str]) -> list[Report]:
    """The reports of the views behind inactive tabs: each tab brought to the front in turn
    (through the blueprint, restored afterwards); adds the views it checked to ``checked``."""
    reports: list[Report] = []
    for path, children in tabs:
        active = base_bp[path]["ContainerBlueprint"].get("active_tab") or children[0]
        for child in children:
            if child == active:
                continue
            bp = {k: dict(v) for k, v in base_bp.items()}
            bp[path] = {"ContainerBlueprint": dict(base_bp[path]["ContainerBlueprint"], active_tab=child)}
            client.set_blueprint(bp, store_id=sid)
            _settled_screenshot(client)
            state = client.get_state()
            now = _shown_views(client, state.views) - checked
            reports += _reports(state, step, now)
            checked |= now
    client.set_blueprint(base_bp, store_id=sid)
    return reports


def capture(
    client,
    rrd: Path,
    steps: list[int],
    out: Path,
    *,
    name: str,
    timeline: str = "step",
    views: bool = False,
    all_tabs: bool = True,
    force: bool = False,
    max_size: int | None = None,
) -> tuple[list[Path], list[Report]]:
    """Screenshots of ``rrd`` at ``steps`` into ``out``; returns (files, reports of every view)."""
    rec, tl = _open(client, rrd, timeline)
    bad = [s for s in steps if not (tl.start <= s <= tl.end)]
    if bad:
        raise ValueError(f"--steps {bad} outside the recording's {timeline!r} timeline [{tl.start}, {tl.end}]")
    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    reports: list[Report] = []
    sid = rec.store_id
    base_bp = client.get_blueprint(store_id=sid).blueprint if all_tabs else None

    def write(path: Path, png: bytes) -> None:
        if path.exists() and not force:
            raise FileExistsError(f"{path} exists (pass --force to overwrite)")
        from hsr._io import atomic_write

        def put(tmp: str) -> None:
            Path(tmp).write_bytes(png)
            os.chmod(tmp, 0o644)  # mkstemp makes it private; a screenshot is for reading

        atomic_write(path, put)
        files.append(path)

    for step in steps:
        client.set_time(timeline, sequence=step, play_state="paused")
        write(out / f"{name}_step{step}.png", _settled_screenshot(client, max_size=max_size))
        state = client.get_state()
        tabs = _tab_containers(base_bp) if base_bp else []
        # Without tabs every visible view is drawn; with tabs ask the viewer which ones are.
        shown = (
            _shown_views(client, state.views) if tabs or not all_tabs else {v.view_id for v in state.views if v.visible}
        )
        if views:
            for v in state.views:
                if v.view_id in shown:
                    write(
                        out / f"{name}_step{step}_{_slug(v.name, v.view_id)}.png",
                        _settled_screenshot(client, v.view_id),
                    )
        reports += _reports(client.get_state(), step, shown)
        checked = set(shown)
        if tabs:
            reports += _check_hidden_tabs(client, sid, base_bp, tabs, step, checked)
        unchecked = [v.name for v in client.get_state().views if v.view_id not in checked]
        if unchecked:
            print(f"step {step}: views never drawn, not checked: {unchecked}", file=sys.stderr)
    return files, reports


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("rrd", nargs="?", help="the recording (.rrd)")
    p.add_argument("--steps", default="1", help="comma-separated time values to capture (default 1)")
    p.add_argument("--timeline", default="step", help="sequence timeline the steps are on (default step)")
    p.add_argument("--size", default="1600x1000", help="viewer window, logical points (default 1600x1000)")
    p.add_argument("--out", default="screenshots", help="output folder (default screenshots/)")
    p.add_argument("--name", default=None, help="file name prefix (default: the recording's stem)")
    p.add_argument(
        "--max-size",
        type=int,
        default=None,
        help="scale the whole-viewer PNGs down to this longest side, pixels (default: full size)",
    )
    p.add_argument("--views", action="store_true", help="also one PNG per drawn view")
    p.add_argument("--no-tabs", action="store_true", help="check only the views of the active tabs")
    p.add_argument("--force", action="store_true", help="overwrite existing PNGs")
    p.add_argument("--rerun", default=None, help="the rerun binary (default: beside this Python, or PATH)")
    p.add_argument("--log", default=None, help="write the viewer's own log here")
    p.add_argument("--check", action="store_true", help="only start the viewer: exit 0 if it runs here, else 3")
    return p.parse_args(argv)


def check_args(a: argparse.Namespace) -> tuple[tuple[int, int], list[int], Path | None]:
    """(window size, steps, the recording or None with --check); ValueError naming the
    argument when one is off."""
    size = parse_size(a.size)
    steps = parse_steps(a.steps)
    if a.max_size is not None and not 64 <= a.max_size <= 8192:
        raise ValueError(f"--max-size must be in 64..8192 pixels, got {a.max_size}")
    if a.check:
        return size, steps, None
    if not a.rrd:
        raise ValueError("rrd: a recording is required (or --check)")
    rrd = Path(a.rrd)
    if not rrd.is_file():
        raise ValueError(f"rrd: no such file: {rrd}")
    return size, steps, rrd


def print_outcome(files: list[Path], reports: list[Report], seconds: float) -> int:
    """The files on stdout, every report and a summary on stderr; the exit status."""
    for f in files:
        print(f)
    for r in reports:
        print(("ERROR " if r.severity == "error" else "warning ") + str(r), file=sys.stderr)
    errors = [r for r in reports if r.severity == "error"]
    print(
        f"{len(files)} screenshots, {len(errors)} view errors, {len(reports) - len(errors)} warnings, {seconds:.1f} s",
        file=sys.stderr,
    )
    return EXIT_VIEW_ERRORS if errors else EXIT_OK


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    try:
        size, steps, rrd = check_args(a)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    t0 = time.monotonic()
    try:
        with headless_viewer(size, rerun=a.rerun, log_path=a.log) as client:
            if a.check:
                print(
                    f"viewer {client.get_state().viewer_version} runs headless here "
                    f"({time.monotonic() - t0:.1f} s to start)"
                )
                return EXIT_OK
            files, reports = capture(
                client,
                rrd,
                steps,
                Path(a.out),
                name=a.name or rrd.stem,
                timeline=a.timeline,
                views=a.views,
                all_tabs=not a.no_tabs,
                force=a.force,
                max_size=a.max_size,
            )
    except ViewerUnavailable as e:
        print(f"viewer unavailable: {e}", file=sys.stderr)
        return EXIT_NO_VIEWER
    except (ValueError, FileExistsError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except (ConnectionError, RuntimeError, TimeoutError) as e:
        # Not a view error: keep exit status 1 for those.
        print(f"the viewer failed during the run: {type(e).__name__}: {e}", file=sys.stderr)
        return EXIT_VIEWER_FAILED
    return print_outcome(files, reports, time.monotonic() - t0)


if __name__ == "__main__":
    sys.exit(main())
