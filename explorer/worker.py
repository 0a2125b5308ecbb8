"""One solve thread. GUI callbacks only submit requests; the latest request wins.

Debounce, leading and trailing edge: a change after a quiet spell starts at once (no added latency);
changes in quick succession wait until DEBOUNCE_S after the last one, so a slider drag ends in one solve.
A newer request cancels the running solve (a threading.Event the solver checks between layers). Results
of superseded requests are dropped, so what reaches the screen always belongs to the newest request.
"""
from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

log = logging.getLogger(__name__)

DEBOUNCE_S = 0.15   # s, quiet time after the last change before a solve starts


@dataclass
class Request:
    id: int
    problem: Any
    due: float                      #: time.monotonic() at which it may start
    submitted: float = field(default_factory=time.monotonic)


class SolveWorker:
    """Runs `solve_fn(problem, on_layer, cancel)` on one thread, newest request first.

    Hooks (all called on the worker thread):
      on_start(req); on_layer(req, j, p_j, reached_j, state_j);
      on_done(req, solution, error) -- exactly one of solution / error is not None.
    finish_fn(solution, superseded) -> solution, if given, runs after the first on_done (the trajectory is on
    screen by then) and its result is delivered by a second on_done: slow steps such as the margin polish and
    the re-simulation follow. A sequence of such functions runs in order, each from the one before and each
    result delivered (the polish, then the certification). superseded() is True once a newer request waits:
    the finish may stop early, and the next stages do not run.
    """

    def __init__(self, solve_fn: Callable, *, on_start=None, on_layer=None, on_done=None, finish_fn=None,
                 debounce_s: float = DEBOUNCE_S, name: str = "solve-worker"):
        self._solve_fn = solve_fn
        self._finish_fn = finish_fn
        self._on_start, self._on_layer, self._on_done = on_start, on_layer, on_done
        self.debounce_s = debounce_s
        self._cond = threading.Condition()
        self._pending: Request | None = None
        self._running: Request | None = None
        self._cancel = threading.Event()
        self._stop = False
        self._next_id = 1
        self._last_submit = -float("inf")
        self.completed = 0                  #: results delivered to on_done
        self.started = 0                    #: requests taken off the queue and solved
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def submit(self, problem, *, debounce: bool = True) -> Request:
        """Queue `problem` (replacing any queued one) and cancel a running solve."""
        with self._cond:
            now = time.monotonic()
            quiet = now - self._last_submit >= self.debounce_s and self._running is None and self._pending is None
            wait = self.debounce_s if debounce and not quiet else 0.0
            req = Request(self._next_id, problem, now + wait, now)
            self._last_submit = now
            self._next_id += 1
            self._pending = req
            if self._running is not None:
                self._cancel.set()
            self._cond.notify_all()
            return req

    def cancel(self) -> bool:
        """Drop the queued request and cancel the running one; True if anything was stopped."""
        with self._cond:
            had = self._pending is not None or self._running is not None
            self._pending = None
            if self._running is not None:
                self._cancel.set()
            self._cond.notify_all()
            return had

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Block until nothing is queued or running; False on timeout."""
        end = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while self._pending is not None or self._running is not None:
                left = None if end is None else end - time.monotonic()
                if left is not None and left <= 0:
                    return False
                self._cond.wait(left)
            return True

    def stop(self, timeout: float = 10.0) -> None:
        with self._cond:
            self._stop = True
            self._pending = None
            self._cancel.set()
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout)

    # ------------------------------------------------------------------ thread
    def _take(self) -> Request | None:
        """Wait for a request whose debounce has expired; None when stopping."""
        with self._cond:
            while True:
                if self._stop:
                    return None
                req = self._pending
                if req is None:
                    self._cond.wait()
                    continue
                left = req.due - time.monotonic()
                if left > 0:
                    self._cond.wait(left)   # a newer submit wakes us and restarts the wait
                    continue
                self._pending = None
                self._running = req
                self._cancel = threading.Event()
                self.started += 1
                return req

    def _superseded(self) -> bool:
        with self._cond:
            return self._pending is not None or self._stop

    def _loop(self) -> None:
        while (req := self._take()) is not None:
            cancel = self._cancel
            sol = err = None
            try:
                if self._on_start is not None:
                    self._on_start(req)
                if self._on_layer is not None:
                    def cb(j, p, reached, state, _req=req):
                        self._on_layer(_req, j, p, reached, state)
                else:
                    cb = None
                sol = self._solve_fn(req.problem, cb, cancel)
            except Exception as e:    # noqa: BLE001 -- any solver failure is reported, never kills the thread
                err = e
            try:
                if not self._superseded() and self._on_done is not None:
                    self._on_done(req, sol, err)
                    stages = self._finish_fn if isinstance(self._finish_fn, (list, tuple)) else \
                        () if self._finish_fn is None else (self._finish_fn,)
                    for stage in stages if err is None else ():
                        if self._superseded():
                            break
                        full = stage(sol, self._superseded)
                        if full is not sol and not self._superseded():
                            self._on_done(req, full, None)
                        sol = full
                    self.completed += 1
            except Exception as e:    # noqa: BLE001 -- a display error must not kill the worker
                log.exception("result display failed: %s: %s", type(e).__name__, e)
            finally:
                with self._cond:
                    self._running = None
                    self._cond.notify_all()
