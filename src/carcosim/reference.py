"""The monolithic reference simulation: the closed loop without any FMU, in-process.

:func:`simulate_sampled` has exactly the sampled-data semantics of the Gauss-Seidel co-simulation: at every
communication point ``t_n = t0 + n h`` the controller samples the plant's pose, its output ``u(t_n)`` is held by
the plant over ``[t_n, t_n+1]``; both blocks are the same :class:`CarPlantModel` and
:class:`IsmcControllerModel` objects the FMUs wrap. :func:`simulate_continuous` integrates the same equations as
one continuous-time system with scipy's ``solve_ivp``; it needs a smooth law (v_c alone or a boundary layer), or,
for ISMC with ``sign`` on the unperturbed car, it follows the ideal sliding motion (equivalent control).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .core.control import (
    IsmcControllerModel, controller_outputs, evaluate_control, initial_controller_state, loss_of_control,
)
from .core.errors import LossOfControl
from .core.plant import CarPlantModel, car_rhs
from .errors import CarcosimError
from .interrupts import HeldInterrupt, multiprocessing_parent, set_up_child, starting_children
from .io.results import COLUMNS, ResultWriter
from .options import Coupling, Engine, choice

__all__ = ["simulate_sampled", "simulate_continuous", "make_row", "rows_to_columns", "BackgroundReference",
           "ReferenceThread"]


def make_row(t, q_plant, u_plant, q_ctrl, ev, q_seen=None):
    """One results row (the layout of :data:`~carcosim.results.COLUMNS`).

    ``q_ctrl`` is the controller's input at t; ``q_seen`` the pose the evaluation ``ev`` used (default q_ctrl).

    Parameters
    ----------
    t : float
        The communication point.
    q_plant, u_plant : tuple
        The plant's outputs and inputs.
    q_ctrl : tuple
        The controller's input at t.
    ev : ControlEvaluation
        The evaluation behind its outputs.
    q_seen : tuple, optional
        The pose ``ev`` used (default ``q_ctrl``).

    Returns
    -------
    tuple of floats
        The row.
    """
    q_seen = q_ctrl if q_seen is None else q_seen
    return (t, *q_plant, *u_plant, *controller_outputs(ev, q_seen), *q_ctrl)


def rows_to_columns(rows) -> dict:
    a = np.asarray(rows, dtype=float)
    return {name: a[:, i] for i, name in enumerate(COLUMNS)}


class _BlockWriter:
    """results.csv of a growing list of rows (or of a 2-d array of them, whole), written a block at a time (the
    master's formatter, the same bytes)."""

    def __init__(self, out_dir, rows):
        from .cosim.observers import BLOCK_ROWS, format_rows  # lazy: only a reference that writes a file needs them

        self.writer, self.rows, self.done = ResultWriter(out_dir), rows, 0
        self.block, self.format = BLOCK_ROWS, format_rows

    def stream(self) -> None:
        """Write the rows so far once a block of them is waiting."""
        if len(self.rows) - self.done >= self.block:
            self.flush()

    def flush(self) -> None:
        """Write the rows not written yet; SIGINT and SIGTERM wait until the file and the count agree (a signal
        in between would have the rows written twice)."""
        with HeldInterrupt():
            if len(self.rows) > self.done:
                self.writer.write_lines(self.format(self.rows[self.done:]), len(self.rows) - self.done)
                self.done = len(self.rows)

    def close(self, complete: bool) -> None:
        """Every row written, then results.csv (``complete``) or results.incomplete.csv."""
        try:
            self.flush()
        finally:
            self.writer.close(complete=complete)


def simulate_sampled(scenario, out_dir=None, progress=None, coupling="gauss-seidel", engine="auto") -> dict:
    """Run ``scenario`` as a sampled-data loop, in one process, without FMUs (the reference of the co-simulation).

    Parameters
    ----------
    scenario : Scenario
        Parameters, step and stop.
    out_dir : path, optional
        Also write the rows to ``out_dir/results.csv``.
    progress : callable, optional
        Called with the number of steps done, every 1000 steps (by the C engine once, at the end).
    coupling : Coupling or str, optional
        ``gauss-seidel``: zero delay, controller before plant (the default). ``jacobi``: the plant receives the
        controller's output computed with the pose of the previous communication point, exactly as in a Jacobi
        co-simulation of the FMUs.
    engine : Engine or str, optional
        ``auto``: the C reference of carcosim's kernel (cosim/_reference.c, the native FMUs' equations) when it is
        built, else this module's loop; ``c``: the C reference (an error if it is not built); ``python``: the
        loop below, the executable specification. Both give the same bits; the C one hands the few cases it does
        not reproduce (a singular law, a non-finite value) to the Python loop.

    Returns
    -------
    dict
        ``{column: numpy array}`` in the layout of :data:`~carcosim.io.results.COLUMNS`.

    Raises
    ------
    LossOfControl
        The loop left the law's domain (the rows so far written as results.incomplete.csv).
    """
    jacobi = choice(Coupling, coupling, "coupling") is Coupling.JACOBI
    engine = choice(Engine, engine, "engine")
    if engine is not Engine.PYTHON:
        from .cosim import kernel as _kernel  # lazy: start-up time

        k = _kernel.load()
        if k is None and engine is Engine.C:
            raise CarcosimError(f"engine 'c': {_kernel.unavailable()}")
        if k is not None:
            outcome = k.reference(scenario.plant, scenario.controller, scenario.start, scenario.step,
                                  scenario.n_steps, jacobi)
            return _outcome(scenario, outcome, out_dir, progress, jacobi)
    return _simulate_sampled_python(scenario, out_dir, progress, jacobi)


def reference_deviation(scenario, coupling, x, y):
    """``(reference rows, deviation)``: the C reference of ``scenario`` compared, row by row as it runs, with a
    co-simulation's plant.x and plant.y columns ``x`` and ``y`` (the largest ``|x - x_ref|`` or ``|y - y_ref|``
    over the rows both have, NaN when one is NaN), with no reference rows in memory; or None where the reference's
    rows are needed to say it: no kernel, or a case the C reference hands back (a loss of control, one for the
    Python loop), which :func:`simulate_sampled` then reproduces, raising as it does. The same numbers as
    comparing :func:`simulate_sampled`'s columns (tests/test_reference.py)."""
    from .cosim import kernel as _kernel  # lazy: start-up time

    k = _kernel.load()
    x, y = np.asarray(x), np.asarray(y)
    if k is None or not _kernel.comparable_columns(x, y):
        return None
    jacobi = choice(Coupling, coupling, "coupling") is Coupling.JACOBI
    status, rows, dev, _why = k.reference_deviation(scenario.plant, scenario.controller, scenario.start,
                                                    scenario.step, scenario.n_steps, jacobi, x, y)
    return (rows, dev) if status == "ok" else None


def _outcome(scenario, outcome, out_dir, progress, jacobi: bool) -> dict:
    """:func:`simulate_sampled`'s result from the C reference's ``(status, rows, why)``: the rows, or the Python
    loop where C handed the scenario back."""
    status, block, why = outcome
    if status == "python":
        return _simulate_sampled_python(scenario, out_dir, progress, jacobi)
    if status not in ("ok", "lost"):
        raise AssertionError(f"the C reference ended {status!r}, which only a cancelled one does")
    return _reference_result(scenario, block, why if status == "lost" else None, out_dir, progress)


def _reference_result(scenario, block, lost, out_dir, progress) -> dict:
    """The C reference's rows as :func:`simulate_sampled` gives them: written to ``out_dir`` (results.csv, or
    results.incomplete.csv and LossOfControl when ``lost`` gives its reason), and as columns."""
    if out_dir is not None:
        writer = _BlockWriter(out_dir, block)  # all the rows at once, as the Python loop's last flush writes them
        try:
            writer.flush()
        except BaseException:
            writer.close(complete=False)
            raise
        writer.close(complete=lost is None)
    if lost is not None:
        raise LossOfControl(scenario.start + (len(block) - 1) * scenario.step, lost)
    if progress is not None:
        progress(scenario.n_steps)
    return {name: block[:, i] for i, name in enumerate(COLUMNS)}  # views, as rows_to_columns gives


def _simulate_sampled_python(scenario, out_dir, progress, jacobi: bool) -> dict:
    """:func:`simulate_sampled`'s loop in Python: the executable specification of the reference."""
    plant = CarPlantModel(scenario.plant)
    ctrl = IsmcControllerModel(scenario.controller)
    t0, h, N = scenario.start, scenario.step, scenario.n_steps
    rows: list[tuple] = []
    writer = _BlockWriter(out_dir, rows) if out_dir is not None else None
    try:
        for n in range(N + 1):
            t = t0 + n * h
            if jacobi and n > 0:
                q_seen = ctrl.q
                ev_out = ctrl.evaluation()  # the output read after the previous step, stale pose
                ctrl.set_pose(plant.q)
                ctrl.evaluation()
            else:
                ctrl.set_pose(plant.q)
                ev_out = ctrl.evaluation()
                q_seen = ctrl.q
            plant.u = (ev_out.u1, ev_out.u2)
            row = make_row(t, plant.q, plant.u, ctrl.q, ev_out, q_seen)
            rows.append(row)
            if writer is not None:
                writer.stream()
            if n == N:
                break
            lost = loss_of_control(ctrl.q, ctrl.w1, ctrl.evaluation(), ctrl.params)
            if lost is not None:  # as the controller FMU refuses its step
                raise LossOfControl(t, lost)
            ctrl.step(t, h)
            plant.step(t, h)
            if progress is not None and (n + 1) % 1000 == 0:
                progress(n + 1)
    except BaseException:
        if writer is not None:
            writer.close(complete=False)
        raise
    if writer is not None:
        writer.close(complete=True)
    return rows_to_columns(rows)


def simulate_continuous(scenario, rtol=1e-10, atol=1e-12) -> dict:
    """Integrate the closed loop in continuous time (no sampling) and return it at the points ``t0 + n h``.

    State ``(x, y, theta, phi, w1, dw1, Z1, Z2)``; ``dw1/dt = dw1 sigma_dot``, ``d(dw1)/dt = W1 sigma_dot``,
    ``dZ/dt = dZ/dsigma * sigma_dot``. For ISMC with sign switching (boundary_layer = 0) a classical solution
    does not exist; on an unperturbed car the ideal sliding motion is followed instead (``v_disc`` replaced by its
    equivalent value ``z_r'''``, or 0 with feed-forward), and a perturbed one is refused.

    Parameters
    ----------
    scenario : Scenario
        Parameters, step (the output grid) and stop.
    rtol, atol : float, optional
        The tolerances of solve_ivp's DOP853.

    Returns
    -------
    dict
        ``{column: numpy array}`` in the layout of :data:`~carcosim.io.results.COLUMNS`.
    """

    from scipy.integrate import solve_ivp  # lazy: start-up time

    cp = scenario.controller
    pp = scenario.plant
    if cp.ismc and cp.boundary_layer == 0.0:
        if pp.perturbation.enabled:
            raise CarcosimError(
                f"scenario {scenario.name!r}: the continuous-time reference needs a smooth law; ISMC with sign "
                "switching on a perturbed car has no classical solution (use v_c alone or boundary_layer > 0)")
        # ideal sliding: ds/dsigma = v_disc - z_r''' = 0  ->  v_disc = z_r''' = feed-forward
        cp = replace(cp, ismc=False, feedforward=True)
    ctrl_params = cp  # the law integrated; differs from scenario.controller only for ideal sliding
    t0, h, N = scenario.start, scenario.step, scenario.n_steps
    w1_0, dw1_0, _ = initial_controller_state(ctrl_params)
    q0 = (pp.x0, pp.y0, pp.theta0, pp.phi0)
    ev0 = evaluate_control(t0, q0, w1_0, dw1_0, (0.0, 0.0), ctrl_params, initialize=True)
    X0 = [*q0, w1_0, dw1_0, ev0.Z[0], ev0.Z[1]]
    pert, L = pp.perturbation, pp.L

    def rhs(t, X):
        q = (X[0], X[1], X[2], X[3])
        ev = evaluate_control(t, q, X[4], X[5], (X[6], X[7]), ctrl_params)
        dq = car_rhs(t, q, (ev.u1, ev.u2), L, pert, act=pp.actuator)
        sd = ev.sigma_dot
        return [dq[0], dq[1], dq[2], dq[3], X[5] * sd, ev.W1 * sd, ev.dZ[0] * sd, ev.dZ[1] * sd]

    times = t0 + np.arange(N + 1) * h
    sol = solve_ivp(rhs, (t0, times[-1]), X0, method="DOP853", t_eval=times, rtol=rtol, atol=atol)
    if not sol.success:
        raise CarcosimError(f"scenario {scenario.name!r}: continuous-time integration failed: {sol.message}")
    rows = []
    for i, t in enumerate(times):
        X = sol.y[:, i]
        q = (X[0], X[1], X[2], X[3])
        ev = evaluate_control(float(t), q, X[4], X[5], (X[6], X[7]), scenario.controller)
        if ctrl_params is not scenario.controller:  # ideal sliding: u of the equivalent control, s of the ISMC
            ev_used = evaluate_control(float(t), q, X[4], X[5], (X[6], X[7]), ctrl_params)
            ev.u1, ev.u2 = ev_used.u1, ev_used.u2
        rows.append(make_row(float(t), q, (ev.u1, ev.u2), q, ev))
    return rows_to_columns(rows)


class ReferenceThread:
    """The C reference of a scenario computing on a thread of its own from the moment it is made (the kernel's call
    releases the Python lock, so it runs while the caller co-simulates): :meth:`result` gives what
    :func:`simulate_sampled` gives (a scenario the C loop hands back is run by the Python loop then, in the
    caller's thread), :meth:`stop` cancels it (the C loop looks at its flag every 1024 steps). Use it as a context
    manager: the thread is stopped when the block ends. The thread touches no signal and no FMU.

    Parameters
    ----------
    kernel : Kernel
        The loaded kernel (:func:`carcosim.cosim.kernel.load`).
    scenario : Scenario
    coupling : Coupling or str, optional
    """

    def __init__(self, kernel, scenario, coupling="gauss-seidel"):
        import ctypes  # lazy: start-up time
        import threading

        self.scenario = scenario
        self.jacobi = choice(Coupling, coupling, "coupling") is Coupling.JACOBI
        self.cancel = ctypes.c_int(0)
        self.outcome: tuple | BaseException | None = None
        sc = scenario
        call = kernel.prepared_reference(sc.plant, sc.controller, sc.start, sc.step, sc.n_steps, self.jacobi,
                                         cancel=self.cancel)  # here: the thread imports nothing
        self.thread = threading.Thread(target=self._compute, args=(call,), name="carcosim-reference")
        try:
            self.thread.start()
        except BaseException:  # a signal while it starts: the caller never gets this object to stop it
            self.cancel.value = 1
            if self.thread.ident is not None:
                self.thread.join()
            raise

    def _compute(self, call):
        try:
            self.outcome = call()
        except BaseException as e:  # noqa: BLE001 - handed to the thread that asks for the result
            self.outcome = e

    def result(self) -> dict:
        """The reference's columns, as :func:`simulate_sampled` returns them (and raises what it raises)."""
        self.thread.join()
        if isinstance(self.outcome, BaseException):
            raise self.outcome
        if self.outcome is None:
            raise AssertionError("the C reference's thread ended without an outcome")
        return _outcome(self.scenario, self.outcome, None, None, self.jacobi)

    def stop(self) -> None:
        self.cancel.value = 1
        self.thread.join()

    def __enter__(self):
        return self

    def __exit__(self, *_exc):
        self.stop()
        return False


class BackgroundReference:
    """The reference a run's check ``agrees_with_reference`` needs, ready when the run is done: :meth:`result`.

    With carcosim's C kernel built, the C reference starts on a thread of its own when the block is entered, while
    the caller co-simulates (its call releases the Python lock; a cancel flag stops it when the block ends first),
    and :meth:`result` waits for it; a scenario the C loop hands back is run by the Python loop then, in the
    caller's thread. Without the kernel (or with ``engine="python"``), :func:`simulate_sampled`'s Python loop runs
    in a process of its own, so that it costs no wall time on a machine with a second core: a spawned interpreter
    (multiprocessing's "spawn", whatever the default start method of the Python in use), never a fork, which could
    deadlock when the caller has threads (an application's, a Dask worker's); the scenario goes to it pickled.

    Use it as a context manager. The process ignores SIGINT and SIGTERM (the caller's to handle), dies with its
    parent (PR_SET_PDEATHSIG), and is killed when the ``with`` block ends unfinished, so an interrupted or failed
    run leaves no process behind, as the thread leaves none running.
    """

    def __init__(self, scenario, coupling="gauss-seidel", engine="auto"):
        self.scenario = scenario
        self.coupling = choice(Coupling, coupling, "coupling")
        self.engine = choice(Engine, engine, "engine")  # python: the Python reference, in the spawned process
        self.proc = None
        self.conn = None
        self.thread: ReferenceThread | None = None

    def __enter__(self):
        from .cosim import kernel  # lazy: start-up time

        k = kernel.load() if self.engine is not Engine.PYTHON else None
        if k is not None:
            self.thread = ReferenceThread(k, self.scenario, self.coupling)
            return self
        import multiprocessing  # lazy: start-up time
        from multiprocessing import resource_tracker

        ctx = multiprocessing.get_context("spawn")
        resource_tracker.ensure_running()  # a spawned child needs it; its launch unblocks SIGINT and SIGTERM
        self.conn, send = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(target=_reference_child, args=(send, self.scenario, self.coupling), daemon=True)
        try:
            with starting_children():  # the child starts with the signals blocked, until it ignores them
                self.proc.start()
        except BaseException:  # a signal delivered as the block ends: __exit__ will not run, so stop it here
            self.__exit__()
            raise
        finally:
            send.close()
        return self

    def result(self) -> dict:
        """The reference's columns (as :func:`simulate_sampled` returns them); a failure of the child as a
        :class:`CarcosimError` with its message."""
        if self.thread is not None:
            try:
                return self.thread.result()
            except Exception as e:  # noqa: BLE001 - as the spawned process reports it
                raise CarcosimError(f"the monolithic reference of {self.scenario.name!r} failed: "
                                    f"{str(e) or type(e).__name__}") from None
        if self.conn is None or self.proc is None:
            raise RuntimeError("BackgroundReference.result: only inside its with block")
        try:
            kind, value = self.conn.recv()
        except EOFError:
            raise CarcosimError("the reference simulation's process ended without a result") from None
        self.proc.join()
        if kind == "error":
            raise CarcosimError(f"the monolithic reference of {self.scenario.name!r} failed: {value}")
        return value

    def __exit__(self, *_exc):
        if self.thread is not None:
            self.thread.stop()
        if self.proc is not None and self.proc.is_alive():
            self.proc.kill()
        if self.proc is not None:
            self.proc.join()
        if self.conn is not None:
            self.conn.close()
        return False


def _reference_child(conn, scenario, coupling):
    import os  # lazy: only in the child
    import signal

    # the parent stops it (its __exit__ kills it); it dies with the parent
    set_up_child({signal.SIGINT: signal.SIG_IGN, signal.SIGTERM: signal.SIG_IGN},
                 parent=multiprocessing_parent())
    try:
        conn.send(("ok", simulate_sampled(scenario, coupling=coupling, engine="python")))
    except BaseException as e:  # noqa: BLE001 - handed to the parent, which raises it
        try:
            conn.send(("error", str(e) or type(e).__name__))
        except BaseException:  # noqa: BLE001 - the parent sees the pipe close
            pass
    finally:
        conn.close()
        os._exit(0)  # no exit handler of the child's imports runs
