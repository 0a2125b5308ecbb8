"""The browser explorer: a viser server wiring GUI controls -> one solve worker -> the 3D scene and panels.

`run(args)` serves it from the command line; tests use `ExplorerApp` in-process (port 0 picks a free port).
"""
from __future__ import annotations

import dataclasses
import ipaddress
import json
import logging
import math
import os
import signal
import socket
import sys
import threading
import time
from datetime import datetime
from pathlib import Path

import numba
import viser
from viser import _messages as viser_messages

from solver import (Budget, Problem, ProblemError, certify_solution, estimate, flat_values, mode_of, polish_solution,
                    resimulate_solution, solve)
from solver.certify import certifiable
from solver.model import schema
from solver.model.program import fly_program
from solver.network.layout import S_BETA, S_R, S_T, S_XTRACK
from solver.network.modes import variant

from .controls import Controls
from .problem_args import budget_from_args, refusal, sci
from .panels import Panels
from .scene import DEFAULT_EXAGGERATION, LabelField, SceneView

log = logging.getLogger(__name__)

LARGE_GRID_ARCS = 50e6          # warn before solving a grid with more arcs than this
PUSH_INTERVAL_S = 0.1           # s, at most ~10 scene pushes a second while labels stream in
GOOD = ("optimal", "unreachable", "undecided", "tolerance_not_met")   # results with a trajectory worth drawing
PROGRAM_DEBOUNCE_S = 0.05       # s, the eq 9 program flight takes ~15 ms: a drag may re-fly it often
CAMERA_NEAR_M, CAMERA_FAR_M = 1e4, 1e8   # m; a 10 km near plane keeps depth precision at Earth scale
# Numba threads for the explorer's solves: leave one core to the server and the browser. With every core
# busy, a preempted OpenMP thread stalls each layer's parallel region at its barrier; on 2 cores a
# single-threaded solve measured 2-5x faster in the app (600 x 60 paper grid 0.18 s against 0.2-1.4 s).
SOLVER_THREADS = max(1, min(numba.config.NUMBA_NUM_THREADS, (os.cpu_count() or 2) - 1))


class PortInUse(OSError):
    pass


RESIM_PENDING = "pending: re-simulating"


def solve_robust(problem: Problem, on_layer=None, cancel=None):
    """solve() on SOLVER_THREADS threads, without the margin polish and the re-simulation: `finish_solution`
    adds them once the network's trajectory is on screen, so a slider change shows the new ascent sooner."""
    numba.set_num_threads(SOLVER_THREADS)   # per calling thread: this is the worker's
    if not problem.options.resimulate:
        sol = solve(problem, on_layer=on_layer, cancel=cancel, polish=False, certify=False)
    else:
        sol = solve(problem.replace(options={"resimulate": False}), on_layer=on_layer, cancel=cancel, polish=False,
                    certify=False)
        sol = dataclasses.replace(sol, problem=problem, resim={"status": RESIM_PENDING})
    if certifiable(problem) is None and sol.status != "cancelled":   # certify_shown follows
        sol = dataclasses.replace(sol, summary=dict(sol.summary, certificate={"status": "pending"}))
    return sol


def finish_solution(sol, superseded=None):
    """The margin polish and the re-simulation of a solution solve_robust returned; a failure is reported,
    never raised (the network's trajectory stays). superseded() True (a newer change waits) stops the polish
    at its next iteration and skips the re-simulation: that result is not shown."""
    numba.set_num_threads(SOLVER_THREADS)
    try:
        sol = polish_solution(sol, stop=superseded)
    except Exception as e:   # noqa: BLE001 -- a failed polish must not hide the trajectory
        log.warning("the margin polish raised %s: %s", type(e).__name__, e)
        sol = dataclasses.replace(sol, pending_polish=None,
                                  summary=dict(sol.summary, polish={"status": f"failed ({type(e).__name__}: {e})"}))
    if sol.resim.get("status") != RESIM_PENDING or (superseded is not None and superseded()):
        return sol
    try:
        return resimulate_solution(sol)
    except Exception as e:   # noqa: BLE001 -- a failed check must not hide the trajectory
        log.warning("re-simulation raised %s: %s", type(e).__name__, e)
        return dataclasses.replace(sol, resim={"status": f"re-simulation failed ({type(e).__name__}: {e})"})


def certify_shown(sol, superseded=None):
    """The certification (solver.certify) of a solution on screen, polished and re-simulated: the collocation
    seeded by its path, in the background. superseded() True skips it (and stops it between its runs); a
    failure is reported in the certificate, never raised."""
    if superseded is not None and superseded():
        return sol
    try:
        return certify_solution(sol, stop=superseded)
    except Exception as e:   # noqa: BLE001 -- a failed certification must not hide the result
        log.warning("the certification raised %s: %s", type(e).__name__, e)
        return dataclasses.replace(sol, summary=dict(sol.summary, certificate={
            "status": "not run", "reason": f"failed ({type(e).__name__}: {e})"}))


def program_inputs(problem: Problem) -> str:
    """What the eq 9 program flight depends on (vehicle, mission, constraints, alpha program, data files and
    the target altitude), as a comparable key: a change elsewhere (weights, network) does not re-fly it."""
    d = problem.to_dict()
    return json.dumps([{k: d.get(k) for k in ("vehicle", "mission", "constraints", "alpha_program", "data")},
                       problem.target_altitude], sort_keys=True, default=str)


def fly_program_job(problem: Problem, on_layer=None, cancel=None) -> dict:
    """The program worker's job (SolveWorker's solve_fn signature): fly_program(problem)."""
    return fly_program(problem)


def port_is_free(host: str, port: int) -> bool:
    if port == 0:
        return True
    fam = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(fam, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)   # as the server will: ignore TIME_WAIT
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


class ExplorerApp:
    """One viser server (shared by every tab), one worker, one scene."""

    def __init__(self, problem: Problem, host: str = "127.0.0.1", port: int = 8080, out: str | Path = "out",
                 budget: Budget | None = None, data_dirs=()):
        self.start_problem = problem
        self.host, self.port, self.out = host, port, Path(out)
        self.budget = budget if budget is not None else Budget()   #: the most one request may cost
        self.data_dirs = tuple(Path(d) for d in data_dirs)        #: --data-dir: folders the data dropdowns list
        self.refused: str | None = None              #: why the last request was refused (over the budget)
        #: the last answer to a request: ("solving", request id), ("invalid", error) or ("refused", why); the status
        #: line says the same until the worker's progress replaces it
        self.answer: tuple[str, object] | None = None
        self.server: viser.ViserServer | None = None
        self.last_requested: Problem | None = None   #: the newest problem handed to the worker
        self.last_request_id = 0
        self.last_solution = None                    #: the newest result delivered (any status)
        self.shown_solution = None                   #: the last good result: the trajectory on screen
        self._field: LabelField | None = None
        self.active_request = None                   #: the request the worker is solving or last solved
        self.done_at = (0, 0.0)                      #: (request id, perf_counter) of the last result pushed
        self.program: dict | None = None             #: the last eq 9 program flight shown (fly_program's dict)
        self._program_key: str | None = None         #: program_inputs() of the last program flight requested
        self.program_at = 0.0                        #: perf_counter when the last program flight was shown
        self._framed: str | None = None              #: model.dynamics of the result the camera last framed
        self._last_push = 0.0
        self._lock = threading.Lock()

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> "ExplorerApp":
        if not port_is_free(self.host, self.port):
            raise PortInUse(f"port {self.port} on {self.host} is already in use (another explorer?); "
                            f"pass --port N, or --port 0 for a free one")
        server = viser.ViserServer(host=self.host, port=self.port, verbose=False)
        if self.port and server.get_port() != self.port:   # lost a race for the port: viser moved on
            server.stop()
            raise PortInUse(f"port {self.port} on {self.host} is already in use; pass --port N")
        self.server = server
        refuse_share_requests(server)
        gui = server.gui
        gui.configure_theme(dark_mode=True, control_width="large", show_share_button=False)
        gui.set_panel_label("Ascent network explorer")
        self.scene = SceneView(server, self.start_problem)
        self.panels = Panels(gui)
        self.controls = c = Controls(gui, self.start_problem, self.data_dirs)
        with gui.add_folder("Solve"):
            self.panels.build_status()
            c.build_solve()
        with gui.add_folder("Summary"):
            self.panels.build_summary()
            c.build_output()
            self.panels.build_paths()
        with gui.add_folder("Display"):
            self.panels.build_legend()
            c.build_display(DEFAULT_EXAGGERATION, self.scene.point_size / 1e3)
        c.build_problem()
        self.panels.build_plots()
        self._wire()
        self._camera_defaults()
        from .worker import SolveWorker
        self.worker = SolveWorker(solve_robust, on_start=self._on_start, on_layer=self._on_layer,
                                  on_done=self._on_done, finish_fn=(finish_solution, certify_shown))
        self.worker.start()
        # The eq 9 program flies on its own thread: with auto re-solve off an alpha-program slider still
        # shows its flight, and it never delays a solve (it is asked for after a result is on screen).
        self.program_worker = SolveWorker(fly_program_job, on_done=self._on_program, debounce_s=PROGRAM_DEBOUNCE_S,
                                          name="program-worker")
        self.program_worker.start()
        self.request_solve(debounce=False)
        return self

    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.host in ("0.0.0.0", "") else self.host
        return f"http://{host}:{self.server.get_port()}"

    def stop(self) -> None:
        if getattr(self, "worker", None) is not None:
            self.worker.stop()
        if getattr(self, "program_worker", None) is not None:
            self.program_worker.stop()
        if self.server is not None:
            self.server.stop()

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Block until no solve is queued or running (and its result is on screen), nor an eq 9 program
        flight (a result asks for one before the solve worker goes idle)."""
        end = None if timeout is None else time.monotonic() + timeout
        if not self.worker.wait_idle(timeout):
            return False
        return self.program_worker.wait_idle(None if end is None else max(end - time.monotonic(), 0.0))

    # ------------------------------------------------------------------ requests
    def request_solve(self, problem: Problem | None = None, *, debounce: bool = False, client=None):
        """Queue a solve of `problem` (default: the GUI's values). Returns the request, or None if invalid or over
        the budget (then nothing starts and the last result stays on screen)."""
        if problem is None:
            try:
                problem = self.controls.problem()
            except ProblemError as e:
                self._invalid(e, client)
                return None
        try:
            cost = estimate(problem)
            if not getattr(cost.mode, "explorable", True):
                raise ProblemError("final.insertion", "'altitude' in the explorer, which does not show the "
                                   f"{cost.mode.network} network's solve yet (`python launch.py solve` does)",
                                   problem.mission.insertion)
            why = refusal(cost, self.budget)
        except ProblemError as e:   # the estimate asks the mode registry first: an unknown options.mode
            self._invalid(e, client)
            return None
        self.refused = why
        if why is not None:
            self.answer = ("refused", why)
            self.panels.set_status(f"**refused**: {why}. Nothing was solved; the last result stays.")
            self.notify("Request refused", why, client=client, color="red")
            return None
        with self._lock:
            self.last_requested = problem
            req = self.worker.submit(problem, debounce=debounce)
            self.last_request_id = req.id
            self.answer = ("solving", req.id)
        return req

    def request_program(self, problem: Problem, *, debounce: bool = False):
        """Queue an eq 9 program flight of `problem` unless the last one requested had the same inputs.
        Returns the request, or None when nothing needed flying."""
        key = program_inputs(problem)
        with self._lock:
            if key == self._program_key:
                return None
            self._program_key = key
            return self.program_worker.submit(problem, debounce=debounce)

    def _invalid(self, err: ProblemError, client=None) -> None:
        self.answer = ("invalid", str(err))
        self.panels.set_status(f"**invalid input**: {err}")
        self.notify("Invalid value", str(err), client=client, color="red")

    def _on_input(self, event) -> None:
        try:
            problem = self.controls.problem()
        except ProblemError as e:
            self._invalid(e, event.client)
            self.controls.note_orbit(None, e)
            return
        self.controls.note_orbit(problem)
        if self.controls.auto.value:
            # The program is flown once this solve's result is on screen (_on_done): never alongside the solve.
            self.request_solve(problem, debounce=True, client=event.client)
        else:
            self.request_program(problem, debounce=True)
            self.panels.set_status("changes not solved yet: press **Solve** (auto re-solve is off)")

    def _wire(self) -> None:
        c, s = self.controls, self.scene
        c.on_change(self._guarded(self._on_input))
        c.solve_btn.on_click(lambda e: self.request_solve(debounce=False, client=e.client))
        c.cancel_btn.on_click(self._on_cancel)
        for button, mode, kind in c.presets:
            button.on_click(lambda e, mode=mode, kind=kind: self._preset(e, mode, kind))
        c.vehicle.on_update(self._on_vehicle)
        c.exaggeration.on_update(lambda e: s.set_exaggeration(e.target.value))
        c.point_size.on_update(lambda e: s.set_point_size(1e3 * e.target.value))
        c.show_nodes.on_update(lambda e: s.set_nodes_visible(e.target.value))
        c.show_resim.on_update(self._on_resim_toggle)
        c.show_program.on_update(self._guarded(self._on_program_toggle))
        c.save_btn.on_click(self._on_save)
        c.record_btn.on_click(self._on_record)
        self.server.on_client_connect(self._on_connect)

    def _preset(self, event, mode, kind: str) -> None:
        """Set a mode's network to its interactive settings, or ("file") to the selected vehicle file's own."""
        sec = mode.settings
        if kind == "interactive":
            try:   # the 3-D preset when the panel's dynamics are rotating
                mode = variant(mode, self.controls.problem().model.dynamics)
            except ProblemError:
                pass
            self.controls.set_section(sec, mode.interactive.get(sec, {}))
        else:
            try:
                file_values = flat_values(self.controls.file_problem())
            except ProblemError as e:
                self.notify("Vehicle file rejected", str(e), client=event.client, color="red")
                return
            self.controls.set_values({s.key: file_values[s.key] for s in schema.section_specs(sec)})
        self._on_input(event)

    def _on_cancel(self, event) -> None:
        if not self.worker.cancel():
            self.notify("Nothing to cancel", "no solve is running", client=event.client)

    def _on_vehicle(self, event) -> None:
        try:
            base = self.controls.base_problem()
            self.controls.load_vehicle_values(base)   # a data file it names must be one the dropdowns offer
        except ProblemError as e:
            self._invalid(e, event.client)
            return
        self._on_input(event)

    def _guarded(self, fn):
        """fn(event), with any error it raises shown in the status line instead of escaping the callback."""
        def call(event):
            try:
                fn(event)
            except Exception as e:   # noqa: BLE001 -- no input may take the GUI down
                log.error("%s: %s", type(e).__name__, e, exc_info=e)
                self.panels.set_status(f"**error** (nothing was solved): {type(e).__name__}: {e}")
        return call

    def _on_program_toggle(self, event) -> None:
        self.scene.set_program_visible(event.target.value)
        self.panels.set_program_visible(event.target.value)

    def _on_resim_toggle(self, event) -> None:
        self.scene.set_resim_visible(event.target.value)
        if self.shown_solution is not None:
            self.panels.set_plots(self.shown_solution, event.target.value)

    # ------------------------------------------------------------------ worker hooks (worker thread)
    def _on_start(self, req) -> None:
        prob = req.problem
        self._field = LabelField(prob)   # before active_request: whoever sees the request sees its field
        self.active_request = req
        self.scene.set_problem(prob)
        lo, hi = self.scene.show_field(self._field, positions=True)
        self.panels.set_legend(lo, hi, self._field.fixed)
        self.panels.set_field_note(self._field)
        mode = mode_of(prob)
        self.panels.set_status(f"solving #{req.id}: {mode.describe(prob)} ...")
        self.panels.set_progress(0.0, running=True)
        arcs = mode.estimate_arcs(prob)
        if arcs is not None and arcs > LARGE_GRID_ARCS:
            text = f"large grid: up to {arcs / 1e6:,.0f} M arcs; this solve takes a while"
            self.panels.set_warning(text)
            self.notify("Large grid", text, color="yellow")
        else:
            self.panels.set_warning(None)
        self._last_push = time.monotonic()

    def _on_layer(self, req, j, p, reached, state) -> None:
        f = self._field
        if f.rotating:   # the 3-DOF labels: also their angle out of the launch plane and their time (ECI)
            f.add_layer(j, p, reached, state[:, S_R], state[:, S_BETA], state[:, S_XTRACK], state[:, S_T])
        else:
            f.add_layer(j, p, reached, state[:, S_R], state[:, S_BETA])
        now = time.monotonic()
        if now - self._last_push >= PUSH_INTERVAL_S:
            self._last_push = now
            lo, hi = self.scene.show_field(positions=False)   # a fixed grid's nodes stay put; labels move
            self.panels.set_legend(lo, hi, f.fixed)
            self.panels.set_progress(j / max(f.n - 1, 1), running=True)

    def _on_done(self, req, sol, err) -> None:
        if err is not None:
            self._show_error(req, err)
            self._program_after(req.problem)
            return
        # The re-simulated copy of a result (the worker's second push) has the same label field: keep it.
        same_field = self.last_solution is not None and sol.labels is self.last_solution.labels
        self.last_solution = sol
        good = sol.status in GOOD
        if not same_field:
            streamed = self._field
            # A rotating solution's positions are (r, beta) only: the streamed field, when it holds every label of
            # this result, also has their times and out-of-plane angles (exact ECI positions).
            if streamed is not None and streamed.rotating and streamed.problem is sol.problem and streamed.matches(sol):
                field = streamed
            else:
                field = LabelField.from_solution(sol)
            lo, hi = self.scene.show_field(field, positions=True)
            self.panels.set_legend(lo, hi, field.fixed)
            self.panels.set_field_note(field)
        s = sol.summary
        head = f"**{sol.status}** (solve #{req.id}, {s.get('total_time_s', math.nan):.2f} s)"
        if good:
            dynamics = sol.problem.model.dynamics
            first = self.shown_solution is None or dynamics != self._framed
            self.shown_solution = sol
            self.scene.show_trajectory(sol.trajectory, sol.resim.get("flight"), good=True, summary=sol.summary)
            if first:   # now the flight's extent is known: frame it (and make Reset View return here)
                self._framed = dynamics
                self._camera_defaults()
                for cl in list(self.server.get_clients().values()):
                    try:
                        self._aim(cl)
                    except Exception:   # noqa: BLE001 -- the tab may have just closed
                        pass
            self.panels.set_summary(sol)
            self.panels.set_plots(sol, self.controls.show_resim.value)
            self.panels.set_status(head)
        else:
            self.scene.set_stale(True)
            if self.shown_solution is not None:
                self.panels.set_summary(self.shown_solution, stale=True)
            self.panels.set_status(f"{head}: {sol.message}. The grey trajectory is the last good one.")
        self.panels.set_progress(1.0 if sol.status != "cancelled" else s.get("layers_done", 0) / mode_of(sol.problem).layers(sol.problem),
                                 running=False)
        if self.done_at[0] != req.id:   # the first push of a request: its trajectory (bench/explorer_latency.py)
            self.done_at = (req.id, time.perf_counter())
        try:
            self.panels.set_verdict(sol, req.id)
        except Exception as e:   # noqa: BLE001 -- an odd verdict must not hide the result
            log.error("%s: %s", type(e).__name__, e, exc_info=e)
            self.panels.set_status(self.panels.status.content + f"  \nverdict not shown: {type(e).__name__}: {e}")
        self._program_after(sol.problem)

    # ------------------------------------------------------------------ the eq 9 program
    def _program_after(self, problem: Problem) -> None:
        """Fly the eq 9 program of a problem whose result is on screen (a no-op when its inputs are unchanged)."""
        try:
            self.request_program(problem)
        except Exception as e:   # noqa: BLE001 -- the program line is an extra; the solve result stands
            log.error("%s: %s", type(e).__name__, e, exc_info=e)

    def _on_program(self, req, result, err) -> None:
        """The program worker's result: the 3D line and the summary rows (program worker thread)."""
        try:
            if err is not None:
                if not isinstance(err, (ProblemError, ValueError, ArithmeticError)):
                    log.error("%s: %s", type(err).__name__, err, exc_info=err)
                result = {"error": f"{type(err).__name__}: {err}"}
                self.scene.show_program(None)
            else:
                planar = " (planar model)" if req.problem.model.dynamics == "rotating" else ""
                self.scene.show_program(result["trajectory"], label=f"eq 9 program{planar}: {result['message']}")
            self.program = result
            self.panels.set_program(result)
            self.program_at = time.perf_counter()
        except Exception as e:   # noqa: BLE001 -- a display failure must not stop later flights
            log.error("%s: %s", type(e).__name__, e, exc_info=e)
            self.panels.set_status(f"**eq 9 program not shown**: {type(e).__name__}: {e}")

    def _show_error(self, req, err) -> None:
        if isinstance(err, ImportError):
            title, text = "Mode not available", (f"the {req.problem.options.mode!r} mode cannot be loaded "
                                                 f"({type(err).__name__}: {err})")
        elif isinstance(err, ProblemError):
            title, text = "Invalid value", str(err)
        else:
            title, text = "Solve failed", f"{type(err).__name__}: {err}"
            log.error("%s: %s", type(err).__name__, err, exc_info=err)
        self.scene.set_stale(True)
        self.panels.set_progress(0.0, running=False)
        self.panels.set_status(f"**error** (solve #{req.id}): {text}. The grey trajectory is the last good one.")
        self.notify(title, text, color="red")

    # ------------------------------------------------------------------ output buttons
    def _stem(self) -> str:
        return "solution-" + datetime.now().strftime("%Y%m%d-%H%M%S")

    def _on_save(self, event) -> None:
        sol = self.last_solution
        if sol is None:
            self.notify("Nothing to save", "no solve has finished yet", client=event.client)
            return
        try:
            paths = sol.save(self.out, stem=self._stem())
        except OSError as e:
            self.notify("Save failed", str(e), client=event.client, color="red")
            return
        lines = [f"saved {k.upper()}: `{p}`" for k, p in paths.items()]
        self.panels.set_paths(lines)
        self.notify("Result saved", ", ".join(str(p) for p in paths.values()), client=event.client, color="green")

    def _on_record(self, event) -> None:
        sol = self.last_solution
        if sol is None:
            self.notify("Nothing to record", "no solve has finished yet", client=event.client)
            return
        try:
            from .recording import record_solution   # here, not at start-up: rerun is slow to import
            path = record_solution(sol, self.out / f"{self._stem()}.rrd")
        except Exception as e:   # noqa: BLE001 -- a recorder failure must not take the server down
            self.notify("Recording failed", f"{type(e).__name__}: {e}", client=event.client, color="red")
            return
        self.panels.set_paths([f"recorded RRD: `{path}`"])
        self.notify("Recording written", str(path), client=event.client, color="green")

    # ------------------------------------------------------------------ clients
    def notify(self, title: str, body: str, *, client=None, color=None) -> None:
        """A notification to one client, or to every connected tab."""
        clients = [client] if client is not None else list(self.server.get_clients().values())
        for cl in clients:
            try:
                cl.add_notification(title, body, auto_close_seconds=8.0, color=color)
            except Exception:   # noqa: BLE001 -- the tab may have just closed
                pass

    def _camera_defaults(self) -> None:
        pos, look, up = self.scene.camera_pose()
        self.server.scene.set_up_direction(tuple(up))
        ic = self.server.initial_camera
        ic.near, ic.far, ic.fov = CAMERA_NEAR_M, CAMERA_FAR_M, math.radians(45)
        ic.position, ic.look_at, ic.up = tuple(pos), tuple(look), tuple(up)

    def _on_connect(self, client) -> None:
        try:
            with client.atomic():
                cam = client.camera
                cam.max_orbit_distance = 10 * CAMERA_FAR_M   # viser's 1e4 default is 10 km here
                cam.min_orbit_distance = 2 * CAMERA_NEAR_M
                cam.near, cam.far = CAMERA_NEAR_M, CAMERA_FAR_M
                cam.fov = math.radians(45)
            self._aim(client)
        except Exception:   # noqa: BLE001 -- a client gone mid-connect must not matter
            pass

    def _aim(self, client) -> None:
        pos, look, up = self.scene.camera_pose()
        with client.atomic():
            client.camera.up_direction = tuple(up)
            client.camera.position = tuple(pos)
            client.camera.look_at = tuple(look)


def start_problem(args) -> Problem:
    """The explorer's first problem: problem_from_args over its mode's interactive settings, so every network
    size the command line leaves open is interactive (the vehicle file's are the slow documented ones)."""
    from .problem_args import problem_from_args
    return problem_from_args(args, defaults=True)


def refuse_share_requests(server: viser.ViserServer) -> None:
    """Drop viser's handler of a client's share-URL request: it opens a public tunnel (share.viser.studio) to
    this server whatever the hidden share button says, and any page a user's browser opens can send it (the
    websocket checks no origin). viser 1.1 (pinned below 1.2) has no public switch for it."""
    server._websock_server.unregister_handler(viser_messages.ShareUrlRequest)


def is_loopback(host: str) -> bool:
    """Whether an address reaches this machine only (127.0.0.0/8, ::1, localhost)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:     # a host name: it may resolve to any interface
        return False


def exposure_warning(host: str, port: int, budget: Budget) -> str | None:
    """What binding beyond loopback means, or None on a loopback address."""
    if is_loopback(host):
        return None
    return (f"bound to {host}: anyone who can reach port {port} can drive the solver (each request within "
            f"--max-arcs {sci(budget.max_arcs)} and --max-memory {budget.max_memory_gb:g} GB; the GUI reads no file "
            f"but the packaged tables and the --data-dir folders). viser has no login: bind 127.0.0.1 behind an "
            f"authenticating reverse proxy instead (README, 'Exposing the explorer')")


def data_dirs(args) -> tuple[Path, ...]:
    """--data-dir folders, each an existing folder (a ProblemError names one that is not)."""
    for d in args.data_dir:
        if not Path(d).is_dir():
            raise ProblemError("--data-dir", "an existing folder", str(d))
    return tuple(Path(d).resolve() for d in args.data_dir)


def run(args) -> int:
    """Serve the explorer until Ctrl+C. Returns the exit code."""
    problem = start_problem(args)
    app = ExplorerApp(problem, host=args.host, port=args.port, out=args.out, budget=budget_from_args(args),
                      data_dirs=data_dirs(args))
    try:
        app.start()
    except PortInUse as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(f"explorer: {app.url}  ({mode_of(problem).describe(problem)}; results go to {app.out}/; Ctrl+C to stop)", flush=True)
    warning = exposure_warning(args.host, app.server.get_port(), app.budget)
    if warning is not None:
        log.warning("%s", warning)
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():   # a service manager's TERM stops it cleanly
        signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
    return 0
