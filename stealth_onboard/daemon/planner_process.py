"""The planner in a child process: :class:`ProcessPlannerWorker`.

A planner that runs in a thread shares the daemon's interpreter lock with the link thread
(HEARTBEAT, telemetry) and the cycle; in its own process it competes only for a core. The
child is started with ``spawn`` (the daemon has threads: ``fork`` would copy held locks). It
builds the planner once from a picklable factory (:class:`ConfiguredPlanner` for the
daemon's configuration), loads the compiled detection kernel if there is one
(``physics.kernel.warm_up``), says "ready", and then plans each request it receives through a
:class:`~.planner_worker.PlanningSession`, so the learned h and the warm-start route stay in
the child between cycles.

Across the boundary:

- a request is the frozen problem without caches: the radar net is sent as its constructor
  fields, the RCS model once per child (then by a token), and the child re-uses its previous
  net object while the picture is unchanged (planners recognise an unchanged picture by it);
- the child builds its termination itself from the budget it is given
  (:func:`~.planner_worker.plan_termination`: ``Deadline(deadline_s)`` on the monotonic
  clock, which is the machine's, so the times it stamps are comparable; or a
  ``WorkBudget(work_units)``), ``| Cancelled()``;
  the cancellation is a shared integer the parent sets to the id of the request to cancel;
- the answer is the :class:`~.planning.result.PlanResult`, the planning times, the error and
  traceback if the planner raised, and the child's peak RSS.

A supervisor thread in the parent does every blocking step (sending, waiting, starting a
replacement), so :meth:`submit` and :meth:`poll` only touch the request and outcome slots.
A child that dies, or gives no answer within ``max(3 x budget, process_timeout_s)``, is
killed and replaced by a fresh one (empty learned h); the request it held ends as an outcome
with ``lost=True`` (judged FAILED: the flown mission is kept), counted in
``WorkerStats.restarts``. :meth:`stop` cancels, asks the child to exit, and terminates then
kills it by PID if it does not within the timeout; the child also exits by itself when its
parent is gone (pipe closed, or ``os.getppid()`` changed).

As with any ``spawn`` child, the child imports the parent's ``__main__`` module: a script that
starts a worker must guard its entry point (``if __name__ == "__main__":``).
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import multiprocessing.connection as mpc
import os
import pickle
import signal
import threading
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

from ..clock import MONOTONIC
from ..planning.termination import Cancelled
from .planner_worker import (
    PlannerWorker,
    PlanningSession,
    PlanOutcome,
    PlanRequest,
    _Worker,
    plan_termination,
)

__all__ = ["ConfiguredPlanner", "PlannerProcessError", "ProcessPlannerWorker", "make_worker",
           "warm_up_kernel"]

log = logging.getLogger(__name__)

_KERNEL = "stealth_onboard.physics.kernel"
_RCS_KEPT = 8  # RCS models remembered per child (the daemon has one)
_PARENT_CHECK_S = 0.5  # how often the child checks that its parent is alive


class PlannerProcessError(RuntimeError):
    """The planner process could not be started (the message says why)."""


def warm_up_kernel() -> float:
    """Compile or load the compiled detection kernel now (``physics.kernel.warm_up``), so
    that no cycle pays for it; seconds taken (0 when there is no such kernel)."""
    t0 = MONOTONIC.now()
    try:
        from ..physics import kernel
    except ModuleNotFoundError as exc:
        if exc.name != _KERNEL:
            raise
        return 0.0
    warm = getattr(kernel, "warm_up", None)
    if warm is not None:
        warm()
    return MONOTONIC.now() - t0


# --------------------------------------------------------------------------------------------
# The daemon's planner as a picklable recipe
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ConfiguredPlanner:
    """``build_planner`` of a configuration's ``planner`` block (name, options, refinement),
    as a factory that pickles: the child process builds the daemon's planner with it."""

    source: str  # the configuration file it was read from
    planner: Any  # config.PlannerConfig

    @classmethod
    def of(cls, config) -> ConfiguredPlanner:
        return cls(config.source, config.planner)

    def __call__(self):
        from .config import build_planner

        return build_planner(self)  # reads .source and .planner only


def make_worker(config, planner=None, factory: Callable[[], Any] | None = None):
    """The daemon's worker: a given ``planner`` object plans in a thread (the caller keeps
    it); otherwise ``factory`` (default: the configured planner) per
    ``config.planner.isolation``. Not started; a thread worker's kernel is warmed up here
    (a process worker's child does it as it starts)."""
    cycle, p = config.cycle, config.planner
    if planner is None and p.isolation == "thread":
        planner = (factory or ConfiguredPlanner.of(config))()
    if planner is not None:
        warm_up_kernel()
        return PlannerWorker(planner, cycle.budget_s, deadline_fraction=cycle.deadline_fraction,
                             work_units=cycle.budget_work)
    return ProcessPlannerWorker(factory or ConfiguredPlanner.of(config), cycle.budget_s,
                                deadline_fraction=cycle.deadline_fraction,
                                work_units=cycle.budget_work,
                                process_timeout_s=p.process_timeout_s,
                                start_timeout_s=p.start_timeout_s)


# --------------------------------------------------------------------------------------------
# What crosses the boundary
# --------------------------------------------------------------------------------------------


def _init_fields(obj, *skip: str) -> dict:
    """The dataclass's constructor fields: what rebuilds it, without derived caches."""
    return {f.name: getattr(obj, f.name) for f in fields(obj) if f.init and f.name not in skip}


class _Packer:
    """Parent side, one per child: requests as plain tuples, each RCS model sent once."""

    def __init__(self):
        self._tokens: dict[int, tuple[int, Any]] = {}  # id(rcs) -> (token, rcs kept alive)
        self._next = 0

    def pack(self, request: PlanRequest) -> tuple:
        problem = request.problem
        net = problem.net
        rcs = net.rcs
        known = self._tokens.get(id(rcs))
        if known is not None and known[1] is rcs:
            token, payload = known[0], None
        else:
            self._next += 1
            token, payload = self._next, rcs
            self._tokens[id(rcs)] = (token, rcs)
            if len(self._tokens) > _RCS_KEPT:
                self._tokens.pop(next(iter(self._tokens)))
        return (type(problem), _init_fields(problem, "net"), type(net),
                _init_fields(net, "rcs"), token, payload, request.seed_km)


def _equal(a: dict, b: dict) -> bool:
    try:
        return bool(a == b)
    except (ValueError, TypeError):  # fields that do not compare to one truth value
        return False


class _Unpacker:
    """Child side: the problem rebuilt, the previous net object re-used while unchanged."""

    def __init__(self):
        self._rcs: dict[int, Any] = {}
        self._net: tuple[type, dict, int, Any] | None = None  # (type, fields, token, net)

    def unpack(self, packed: tuple):
        ptype, pfields, ntype, nfields, token, payload, seed = packed
        if payload is not None:
            self._rcs[token] = payload
            if len(self._rcs) > _RCS_KEPT:
                self._rcs.pop(next(iter(self._rcs)))
        last = self._net
        if (last is not None and last[0] is ntype and last[2] == token
                and _equal(last[1], nfields)):
            net = last[3]
        else:
            net = ntype(**nfields, rcs=self._rcs[token])
            self._net = (ntype, nfields, token, net)
        return ptype(**pfields, net=net), seed


class _CancelFlag:
    """``Cancelled``'s event in the child: set once the parent's shared integer reaches the
    id of the request being planned."""

    def __init__(self, shared, request_id: int):
        self._shared, self._id = shared, request_id

    def is_set(self) -> bool:
        return self._shared.value >= self._id

    def set(self) -> None:
        self._shared.value = max(self._shared.value, self._id)


# --------------------------------------------------------------------------------------------
# The child
# --------------------------------------------------------------------------------------------


def _peak_rss_kib() -> int:
    try:
        import resource
    except ImportError:  # not on this platform
        return 0
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)  # KiB on Linux


def _watch_parent(parent_pid: int) -> None:
    while True:
        MONOTONIC.sleep_until(MONOTONIC.now() + _PARENT_CHECK_S)
        if os.getppid() != parent_pid:
            os._exit(3)  # orphaned: nobody will read an answer


def _send(conn, message: tuple) -> None:
    """Pickled first, so an answer that does not pickle becomes an error answer."""
    try:
        data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as exc:  # a planner's result with something unpicklable in it
        if message[0] != "done":
            raise
        kind, rid, _result, started, finished, _err, _tb, cancelled, rss = message
        data = pickle.dumps((kind, rid, None, started, finished,
                             f"result not picklable: {type(exc).__name__}: {exc}", "",
                             cancelled, rss))
    conn.send_bytes(data)


def _child_main(conn, cancel_upto, factory, parent_pid: int) -> None:
    """The planner process: start, say ready, plan requests until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops us (Ctrl-C hits the group)
    logging.basicConfig(level=logging.WARNING,
                        format="planner-process %(levelname)s %(name)s: %(message)s")
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="parent-watch",
                     daemon=True).start()
    t0 = MONOTONIC.now()
    try:
        session = PlanningSession(factory())  # first: bad options fail at once
        warm_s = warm_up_kernel()
    except Exception as exc:
        import traceback

        with contextlib.suppress(OSError):
            _send(conn, ("failed", f"{type(exc).__name__}: {exc}", traceback.format_exc()))
        return
    _send(conn, ("ready", os.getpid(), warm_s, MONOTONIC.now() - t0, _peak_rss_kib()))
    unpacker = _Unpacker()
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return  # the parent is gone
        if message[0] == "stop":
            return
        _, rid, packed, (deadline_s, work_units), fresh = message
        started = MONOTONIC.now()
        try:
            problem, seed = unpacker.unpack(packed)
        except Exception as exc:
            import traceback

            finished = MONOTONIC.now()
            _send(conn, ("done", rid, None, started, finished,
                         f"{type(exc).__name__}: {exc}", traceback.format_exc(), False,
                         _peak_rss_kib()))
            continue
        cancel = Cancelled(_CancelFlag(cancel_upto, rid))
        termination = plan_termination(deadline_s, work_units, started) | cancel
        result, error, trace = session.run(problem, seed, termination, fresh)
        finished = MONOTONIC.now()
        _send(conn, ("done", rid, result, started, finished, error, trace,
                     cancel.should_stop(), _peak_rss_kib()))


# --------------------------------------------------------------------------------------------
# The parent
# --------------------------------------------------------------------------------------------


class _Lost(Exception):
    """The child died or stopped answering (the message says which)."""


class _Stopping(Exception):
    """stop() was called while the supervisor waited."""


class ProcessPlannerWorker(_Worker):
    """Plans each :class:`PlanRequest` in a child process (see the module docstring).

    ``factory`` is a picklable callable that returns a planner (built in the child: a
    top-level function or class, or :class:`ConfiguredPlanner`). A request with no answer
    within ``max(3 * budget_s, process_timeout_s)`` loses its process; the first start
    may take up to ``start_timeout_s`` (the kernel's compilation on a slow computer). Same
    interface as :class:`~.planner_worker.PlannerWorker`, plus :attr:`pid`.
    """

    def __init__(self, factory: Callable[[], Any], budget_s: float, *, window: int = 1000,
                 tolerance_s: float = 0.0, deadline_fraction: float = 0.85,
                 process_timeout_s: float = 5.0, start_timeout_s: float = 120.0,
                 name: str = "planner-process", work_units: float | None = None):
        super().__init__(budget_s, window=window, tolerance_s=tolerance_s,
                         deadline_fraction=deadline_fraction, work_units=work_units)
        if not (process_timeout_s > 0 and start_timeout_s > 0):
            raise ValueError("process_timeout_s and start_timeout_s must be > 0")
        self.factory = factory
        self.answer_timeout_s = max(3.0 * self.budget_s, float(process_timeout_s))
        self.start_timeout_s = float(start_timeout_s)
        self.name = name
        self._ctx = mp.get_context("spawn")
        self._cancel_upto = self._ctx.RawValue("q", 0)  # cancel requests with id <= this
        self._rid = 0  # the last request id sent
        self._running_rid = 0  # the request the child is planning (0: none)
        self._proc = None
        self._conn = None
        self._packer = _Packer()
        self._up = threading.Event()  # the first child is ready, or could not start
        self._start_error = ""
        self._stop_by = float("inf")  # monotonic time by which stop() wants the child gone
        self.warm_up_s = float("nan")  # the last child's kernel warm-up, s
        self.child_peak_rss_mb: float | None = None  # the largest peak RSS of any child, MiB
        self._thread = threading.Thread(target=self._supervise, name=f"{name}-supervisor",
                                        daemon=True)

    # -- lifetime ---------------------------------------------------------------------------

    def start(self, wait: bool = True) -> ProcessPlannerWorker:
        """Start the child (and with ``wait`` wait until it is ready, see :meth:`wait_ready`)."""
        self._thread.start()
        if wait:
            self.wait_ready()
        return self

    def ready_now(self) -> bool:
        """The first child said ready, or could not start (:meth:`wait_ready` says which)."""
        return self._up.is_set()

    def wait_ready(self, timeout_s: float | None = None,
                   abort: threading.Event | None = None) -> None:
        """Block until the first child said ready; :class:`PlannerProcessError` if it could
        not start (its error, or no "ready" within the start timeout), or if ``abort`` is
        set meanwhile (a stop asked for during the start)."""
        limit = self.start_timeout_s + 5.0 if timeout_s is None else timeout_s
        end = MONOTONIC.now() + limit
        while not self._up.wait(min(0.1, max(end - MONOTONIC.now(), 0.0))):
            if abort is not None and abort.is_set():
                raise PlannerProcessError("stopped while the planner process started")
            if MONOTONIC.now() >= end:
                raise PlannerProcessError(f"the planner process was not ready within "
                                          f"{limit:g} s")
        if self._start_error:
            raise PlannerProcessError(self._start_error)

    def stop(self, timeout_s: float = 2.0) -> bool:
        """Cancel the running request, stop the child (terminated, then killed, by PID if it
        does not exit within ``timeout_s``); True if everything ended in time."""
        with self._cond:
            self._stop = True
            self._pending = None
            self._stop_by = MONOTONIC.now() + timeout_s
            if self._running_rid:
                self._cancel_upto.value = self._running_rid
            self._cond.notify_all()
            proc = self._proc
        if self._thread.is_alive():
            self._thread.join(timeout_s + 2.0)
        if self._proc is not None:  # the supervisor did not get to it
            proc = self._proc
        if proc is not None and proc.is_alive():
            _reap(proc, 0.0)
        return not self._thread.is_alive() and (proc is None or not proc.is_alive())

    def cancel(self) -> None:
        """Stop the running request early (its outcome still arrives, marked cancelled)."""
        with self._cond:
            if self._running_rid:
                self._cancel_upto.value = self._running_rid

    @property
    def pid(self) -> int | None:
        """The current child's process id (None while none runs)."""
        proc = self._proc
        return None if proc is None else proc.pid

    def _running_now(self) -> bool:
        return self._running_rid != 0

    # -- the supervisor thread --------------------------------------------------------------

    def _supervise(self) -> None:
        backoff_s = 1.0
        try:
            while not self._stop:
                if self._proc is None:
                    try:
                        self._spawn()
                    except _Stopping:
                        return
                    except _Lost as exc:
                        if not self._up.is_set():  # the first start: start() reports it
                            self._start_error = str(exc)
                            return
                        log.error("event=planner_process_start_failed reason=%r retry_s=%g",
                                  str(exc), backoff_s)
                        with self._cond:
                            self._cond.wait(backoff_s)
                        backoff_s = min(2.0 * backoff_s, 30.0)
                        continue
                    backoff_s = 1.0
                    self._up.set()
                try:
                    self._serve_one()
                except _Stopping:
                    return
                except _Lost as exc:
                    self._replace(str(exc))
        except Exception:  # a bug here must not pass in silence: no plan would come again
            log.exception("event=planner_supervisor_failed")
            raise
        finally:
            self._up.set()
            self._close_child()

    def _spawn(self) -> None:
        """Start a child and wait for its "ready" (raises _Lost, _Stopping)."""
        parent_end, child_end = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(target=_child_main, name=self.name, daemon=True,
                                 args=(child_end, self._cancel_upto, self.factory, os.getpid()))
        try:
            proc.start()  # pickles the factory
        except Exception as exc:
            parent_end.close()
            raise _Lost(f"could not be started: {type(exc).__name__}: {exc}") from exc
        finally:
            child_end.close()
        self._proc, self._conn, self._packer = proc, parent_end, _Packer()
        try:
            message = self._receive(MONOTONIC.now() + self.start_timeout_s, "start")
        except _Lost:
            self._close_child(grace_s=0.0)
            raise
        if message[0] == "failed":
            self._close_child(grace_s=0.0)
            raise _Lost(message[1])
        _, pid, warm_s, setup_s, rss_kib = message
        self.warm_up_s = warm_s
        self._note_rss(rss_kib)
        log.info("event=planner_process_ready pid=%d warm_up_s=%.3f start_s=%.3f", pid, warm_s,
                 setup_s)

    def _serve_one(self) -> None:
        """Wait for a request (watching the idle child), send it, wait for its answer."""
        with self._cond:
            while self._pending is None and not self._stop:
                self._cond.wait(_PARENT_CHECK_S)
                if self._pending is None and not self._stop and not self._proc.is_alive():
                    raise _Lost(self._death())
            if self._stop:
                raise _Stopping
            request, fresh = self._take()
            self._rid += 1
            rid = self._rid
            self._running_rid = rid
        sent = MONOTONIC.now()
        try:
            try:
                self._conn.send(("plan", rid, self._packer.pack(request),
                                 (self.deadline_s, self.work_units), fresh))
            except (OSError, EOFError) as exc:
                raise _Lost(self._death()) from exc
            message = self._receive(sent + self.answer_timeout_s, "answer")
        except _Lost as exc:
            now = MONOTONIC.now()
            outcome = PlanOutcome(request, None, sent, now, over_budget=self._over(sent, now),
                                  error=f"planner process {exc}", lost=True)
            with self._cond:
                self._running_rid = 0
                self._finish(outcome)
            raise
        except _Stopping:
            with self._cond:
                self._running_rid = 0
            raise
        _, answered, result, started, finished, error, trace, cancelled, rss_kib = message
        self._note_rss(rss_kib)
        if error:
            log.error("planner raised on picture %d (in its process)\n%s",
                      request.picture_id, trace or error)
        outcome = PlanOutcome(request, result, started, finished,
                              over_budget=self._over(started, finished), error=error,
                              cancelled=cancelled)
        with self._cond:
            self._running_rid = 0
            if answered == rid:
                self._finish(outcome)

    def _receive(self, until_s: float, what: str) -> tuple:
        """The child's next message before ``until_s`` (raises _Lost, _Stopping)."""
        conn, proc = self._conn, self._proc
        while True:
            now = MONOTONIC.now()
            if self._stop and now >= self._stop_by:
                raise _Stopping
            left = until_s - now
            if left <= 0:
                if what == "start":
                    raise _Lost(f"was not ready within {self.start_timeout_s:g} s")
                raise _Lost(f"no answer in {self.answer_timeout_s:g} s")
            ready = mpc.wait([conn, proc.sentinel], timeout=min(left, 0.1))
            if conn in ready or (ready and conn.poll(0)):
                try:
                    return pickle.loads(conn.recv_bytes())
                except (EOFError, OSError) as exc:
                    raise _Lost(self._death()) from exc
            if ready:  # the sentinel only: dead, nothing left in the pipe
                raise _Lost(self._death())

    def _death(self) -> str:
        """Why the child is gone, short enough for a STATUSTEXT."""
        proc = self._proc
        proc.join(1.0)
        code = proc.exitcode
        return "pipe closed" if code is None else f"died (exit code {code})"

    def _replace(self, why: str) -> None:
        """Kill the lost child and count its replacement (started by the supervisor loop)."""
        proc = self._proc
        log.warning("event=planner_process_lost pid=%s reason=%r", proc.pid if proc else None,
                    why)
        self._close_child(grace_s=0.0)
        with self._cond:
            if not self._stop:
                self._n["restarts"] += 1
                self.last_restart = why

    def _close_child(self, grace_s: float | None = None) -> None:
        """Ask the child to exit, then terminate and kill it; no process is left behind."""
        proc, conn = self._proc, self._conn
        self._proc = self._conn = None
        if proc is None:
            return
        if grace_s is None:
            grace_s = max(0.0, min(self._stop_by - MONOTONIC.now(), 2.0))
        if conn is not None:
            with contextlib.suppress(OSError, EOFError, ValueError):
                if proc.is_alive() and grace_s > 0:
                    conn.send(("stop",))
        _reap(proc, grace_s)
        if conn is not None:
            conn.close()

    def _note_rss(self, rss_kib: int) -> None:
        if rss_kib:
            mb = round(rss_kib / 1024.0, 1)
            self.child_peak_rss_mb = max(self.child_peak_rss_mb or 0.0, mb)


def _reap(proc, grace_s: float) -> None:
    """Wait ``grace_s`` for ``proc`` to exit, then SIGTERM, then SIGKILL; joined."""
    proc.join(grace_s)
    if proc.is_alive():
        proc.terminate()
        proc.join(1.0)
    if proc.is_alive():
        proc.kill()
        proc.join(5.0)
