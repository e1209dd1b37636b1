"""The gap test's step control after the sigma_xx ramp: the opening phase.

Under crack-opening or grip control (:func:`opening_phase`) each step starts from the
IMPL-EX predictor and is cut until its damage change against the predictor is within
``solver.damage_tolerance`` (staggered: its fixed-point passes settle too). Under
dissipation control (:func:`dissipation_phase`) the steps are those of
:class:`~fenics_triad.fem.pathfollow.DissipationPath`. Both commit each converged step
to the run's record (:class:`~fenics_triad.gaptest.specimen.GapTestRun`) and end at
separation or the grip travel (:func:`end_of_step`), the last of the ligament under grip
control where the opening gauges no longer steer.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import TYPE_CHECKING

from ..errors import SolverStopped
from ..fem.pathfollow import DissipationPath
from ..fem.solver import NewtonResult

if TYPE_CHECKING:
    from .specimen import GapTest, GapTestRun

__all__ = ["dissipation_phase", "end_of_step", "opening_phase"]

log = logging.getLogger(__name__)


def _finish_jump(solver, problem, target, mode, sol, res, err):
    """More staggered passes (up to 10 x max_staggers) at a fixed control; if a solve
    fails on the way, the state it started from is kept. Returns (res, err, passes).

    Plain passes first. Where they stop shrinking the change (over 20 passes), two
    points are taking turns to load, a two-cycle that plain passes do not leave; the
    rest of the passes are then relaxed by half."""
    start, lam = problem.state_arrays(), solver.lam
    tol, cap = sol.stagger_tolerance, 10 * sol.max_staggers
    changes = []

    def stalled(change):
        changes.append(change)
        return len(changes) > 20 and changes[-1] > 0.98 * changes[-21]

    def relaxed():
        problem.correct(relaxation=0.5)

    more, err_more, passes = solver.stagger(target, mode, tol, cap, res, err, stop=stalled)
    if more.converged and err_more > tol and passes < cap:
        more, err_more, extra = solver.stagger(target, mode, tol, cap - passes, more,
                                               err_more, correct=relaxed)
        passes += extra
    if more.converged:
        return more, err_more, passes
    problem.set_state_arrays(dict(w=start["w"], kappa_trial=start["kappa_trial"]))
    solver.set_grip_displacement(lam)
    problem.update()
    res.iterations = more.iterations  # the failed passes were spent all the same
    return res, err, passes


@dataclasses.dataclass
class _Attempt:
    """One try at an opening-phase step (:func:`_try_opening_step`)."""

    res: NewtonResult  # passes included
    #: the last pass's damage change (staggered), else the predictor's error
    err: float = 0.0
    #: the predictor's error against the converged state
    err_pred: float = 0.0
    passes: int = 0
    #: the predictor's error is within bounds (the step's size fits)
    ok: bool = False
    #: its passes did not settle and were finished at this control (the jump rule)
    by_jump_rule: bool = False
    accepted: bool = False


def _try_opening_step(gap_test: GapTest, target: float, mode: str, ratio: float,
                      last: bool, err_cut: float, stag_cut: float) -> _Attempt:
    """Solve one opening-phase step from the IMPL-EX predictor (``ratio``: this step's
    size over the last one's) and decide whether it is taken.

    The predictor's error keeps the step (and the curve's sampling) small where damage
    grows; a step is taken when it is within twice ``solver.damage_tolerance``, when
    halving the step no longer reduces it (``err_cut``: the error of the last cut; an
    unstable jump that no step resolves, which the curve shows) or at the smallest step
    (``last``). Staggered passes that do not settle are judged the same way against
    ``stag_cut``."""
    problem, solver, sol = gap_test.problem, gap_test.solver, gap_test.scene.solver
    tol = sol.damage_tolerance
    problem.extrapolate(ratio)
    at = _Attempt(solver.solve(target, mode))
    if at.res.converged:
        problem.update()
        at.err = at.err_pred = problem.implex_error()
        if not math.isfinite(at.err_pred):  # NaN/Inf damage: a failed step
            at.res.converged, at.res.reason = False, "NaN/Inf damage"
    if not at.res.converged:
        return at

    def within(e):
        return e <= 2 * tol or e > 0.75 * err_cut or last

    at.ok = within(at.err_pred)
    if at.ok and sol.scheme == "staggered" and problem.has_history:
        kappa_pred = problem.kappa_trial.x.array.copy()
        omega_pred = problem.damage_values(kappa_pred)

        def moved():  # from the predictor, so far
            return problem.damage_change(kappa_pred, omega_pred)

        # a step that the passes carry beyond the tolerance is cut at once
        at.res, at.err, at.passes = solver.stagger(target, mode, sol.stagger_tolerance,
                                              sol.max_staggers, at.res, at.err,
                                              stop=lambda _: not within(moved()))
        if not at.res.converged:
            return at
        # the predictor's error against the converged (implicit) state
        at.err_pred = moved()
        at.ok = within(at.err_pred)
        # passes that do not settle: the same rule
        settled = at.err <= sol.stagger_tolerance or at.err > 0.75 * stag_cut
        at.by_jump_rule = at.ok and settled and at.err > sol.stagger_tolerance
        if at.by_jump_rule:
            # a jump that no smaller step resolves: its passes go on at this control to
            # the state it jumps to (fewer, settled steps)
            at.res, at.err, more = _finish_jump(solver, problem, target, mode, sol, at.res, at.err)
            at.passes += more
            at.err_pred = moved()
        at.accepted = at.ok and (settled or last)
        if at.ok and not at.accepted:
            at.res.reason = f"staggering error {at.err:.3g} after {at.passes} passes"
    else:
        at.accepted = at.ok
    if not at.ok:
        at.res.reason = f"predictor error {at.err_pred:.3g}"
    return at


def opening_phase(gap_test: GapTest, run: GapTestRun) -> str:
    """Steps under crack-opening or grip control (IMPL-EX or staggered), each cut until
    :func:`_try_opening_step` takes it; the last of the ligament may go on under grip
    control (``solver.tail_grip_fraction``)."""
    problem, solver = gap_test.problem, gap_test.solver
    sol, state = gap_test.scene.solver, run.state
    if state.mode is None:
        state.mode = "opening" if sol.control == "crack_opening" else "grip"
    if state.tau is None:  # a fresh start (a restart brings its controller state)
        state.tau = solver.opening() if state.mode == "opening" else solver.lam
        state.dtau = sol.initial_step
    tau, dtau, dtau_prev = state.tau, state.dtau, state.dtau_prev
    tol = sol.damage_tolerance
    staggered = sol.scheme == "staggered" and problem.has_history
    while state.opening_steps < sol.max_steps:
        mode = state.mode
        w0, lam0 = solver.state()
        # after a step whose passes halving did not settle, unsettled passes are finished
        # at once (the jump rule) rather than cut first: cutting again only to grow back
        # can lock the step size near its floor for the rest of a run
        held = state.hold_passes
        cuts, err_cut, stag_cut, spent = 0, math.inf, (0.0 if held else math.inf), 0
        while True:
            at = _try_opening_step(gap_test, tau + dtau, mode,
                                   0.0 if dtau_prev is None else dtau / dtau_prev,
                                   dtau * 0.5 < sol.min_step, err_cut, stag_cut)
            if at.accepted:
                break
            if at.res.converged:
                if at.ok:
                    stag_cut = at.err
                else:
                    err_cut = at.err_pred
            spent += at.res.iterations
            solver.set_state(w0, lam0)
            cuts += 1
            dtau *= 0.5 if at.res.converged else 0.25
            log.debug("step %d cut (%s), step size %.3g", state.step + 1, at.res.reason, dtau)
            if dtau < sol.min_step:
                if mode == "opening" and state.in_tail(sol.tail_grip_fraction):
                    # the last of the ligament: the opening gauges no longer control the
                    # path; finish under grip control as the machine does (a drop at fixed
                    # grip shows where the snap-back could not be followed)
                    log.warning("tail under grip control from step %d (P = %.3g N)",
                                state.step, state.P_prev)
                    state.mode, state.grip_tail_step = "grip", state.step
                    mode, tau, dtau, dtau_prev = "grip", lam0, sol.initial_step, None
                    continue
                raise SolverStopped(f"step below solver.min_step at {mode} {tau:.4g} m "
                                    f"({at.res.reason})")
        res, err, err_pred = at.res, at.err, at.err_pred
        tau += dtau
        res.iterations += spent  # the cost of the step, rejected attempts included
        unsettled = staggered and err > sol.stagger_tolerance
        jump = err_pred > 2 * tol or unsettled
        P = run.commit("opening", res, err, cuts, at.passes, jump, unsettled)
        dtau_prev = dtau
        # the predictor's error sets the next step (staggered: it keeps the passes few)
        grow = 2.0 if err_pred == 0 else min(2.0, max(0.5, 0.9 * tol / err_pred))
        dtau = min(sol.max_step, dtau * grow)
        state.tau, state.dtau, state.dtau_prev = tau, dtau, dtau_prev
        state.opening_steps += 1
        state.hold_passes = at.by_jump_rule and (held or stag_cut < math.inf)
        run.save_checkpoint()
        reason = end_of_step(gap_test, state, P)
        if reason:
            return reason
    raise SolverStopped(f"solver.max_steps = {sol.max_steps} reached before separation")


def end_of_step(gap_test: GapTest, state, P: float) -> str | None:
    """Why the run ends after a converged step at force P, or None: separation (the force
    below solver.stop_force_fraction of P_max after the peak and a yarn rupture), or the
    grip travel. Raises SolverStopped where the travel ends a run that could separate."""
    sol, load, lam = gap_test.scene.solver, gap_test.scene.loading, gap_test.solver.lam
    if state.P_max > 0 and state.step_Pmax < state.step and \
            P < sol.stop_force_fraction * state.P_max and \
            state.first_rupture is not None:
        return "separation"
    if abs(lam) > load.max_grip_travel:
        e = gap_test.model.effects
        if not (e.yarn_axial_damage or e.yarn_transverse_damage):
            # intact yarns bridge any crack: separation is impossible, the travel ends it
            return "grip travel reached"
        raise SolverStopped(f"grip travel {lam:.4g} m > loading.max_grip_travel "
                            f"before separation (force {P:.4g} N)")
    return None


def dissipation_phase(gap_test: GapTest, run: GapTestRun) -> str:
    """Opening phase under dissipation control (solver.control = "dissipation"): opening
    control until a step releases solver.release_switch of the ligament's fracture energy,
    then steps of released secant energy (fem/pathfollow.py), back to opening control where a
    crack arrests, and the last of the ligament under grip control."""
    solver, sol, state = gap_test.solver, gap_test.scene.solver, run.state
    # the symmetric half has no left tip to bifurcate with
    perturb = gap_test.break_symmetry if gap_test.mirror == 1 else None
    path = DissipationPath(solver, gap_test.path_settings, perturb=perturb)
    if state.path is not None:  # a restart
        path.restore(state.path, run.saved)
    while state.opening_steps < sol.max_steps:
        opening_n = solver.opening()
        try:
            out = path.step()
        except SolverStopped:
            if path.mode == "grip" or not state.in_tail(sol.tail_grip_fraction):
                raise
            # the last of the ligament: no control but the grip's finds the path (the
            # opening gauges are broken through); finish as the testing machine does
            log.warning("tail under grip control from step %d (P = %.3g N)", state.step,
                        state.P_prev)
            state.grip_tail_step = state.step
            path.to_grip(sol.initial_step)
            continue
        jump = out.mode == "jump"
        P = run.commit("opening", out.result, 0.0, out.cuts,
                       control="grip" if jump else out.mode, resolved=not jump, jump=jump)
        path.accepted(out, solver.opening() - opening_n)
        state.opening_steps += 1
        state.mode, state.path = path.mode, path.state()
        run.save_checkpoint(path.trail_arrays())
        reason = end_of_step(gap_test, state, P)
        if reason:
            return reason
    raise SolverStopped(f"solver.max_steps = {sol.max_steps} reached before separation")
