"""Dissipation-controlled path following: the steps of an implicit damage solve.

A step is one :meth:`~fenics_triad.solver.BorderedNewton.solve` under one of three
controls:

- ``opening`` (indirect displacement control by the crack-opening gauge) while nothing
  dissipates: the elastic loading, and a crack that has arrested;
- ``dissipation`` once a step releases more than ``PathSettings.switch_release``: each
  step releases ``dtau`` of secant energy by its damage growth, so a snap-back of the
  grip or of the opening is traced step by step (the grip travels back) instead of
  jumped;
- ``grip`` for the tail, when the caller hands it over (:meth:`DissipationPath.to_grip`).

Step sizes follow Newton's iteration count over the step's attempts (target
``target_iterations``: grow by at most ``growth``, shrink by 0.5^((n - target)/4), as
PyFEM's dissipated-energy solver does), ``dtau`` is capped by ``release_cap``. A step
cut on the way is therefore shrunk once more: after a cut a cell is snapping, and a next
step sized by the converged solve alone failed again and again on the reference scene.
Past that, a step that converges in fewer iterations than the target grows by up to
``recovery`` (not ``growth``) until it is back at the size the cut step converged at: the
cut is a kink crossed (a point's onset, a stage's end), not a harder stretch of path, and
regrowing from half that size by at most 1.25x a step took a quarter of the reference
scene's steps at 0 kPa. A
dissipation step is predicted by extrapolating (w, lambda) from the last two, and its
points that turn between loading and unloading twice are held at kappa_n (under the
other controls only once a solve of the step has failed; HistoryBounds). A failed solve
is cut by ``cut``; below 1e-2 ``switch_release`` (cut there, or drifted there by steps
that converge within one iteration over the target) a dissipation step gives way to
opening control (nothing releases there any more: an arrested crack reloads), and an
opening step that releases more than ``release_cap`` is cut and handed back; if dissipation
control then finds no state down to its floor, that opening step is taken when it comes
back (a converged state that releases more than the cap, rather than a jump). A dissipation step
whose grip moves more than 4x the largest of its last five is refused as well: it has
left the path for another branch (an unloaded specimen whose compressed cells damage,
eq. 17 squaring their strains), which a smaller step does not reach.

An attempt is cut after ``PathSettings.attempt_limit`` iterations. Where no control
finds the next state so (``max_cuts`` cuts, or both controls below their floors), the
step is tried again from its start with attempts of ``max_iterations``, and the steps
after it too until one converges within the limit at its first attempt. Where that
finds none either within ``patient_cuts`` cuts (the retries that find one do so within
two on the reference scene; each further cut costs up to two 40-iteration attempts), the
step ends in an unstable jump at the grip's place
(:meth:`DissipationPath._jump`, counted and its release booked as dissipated).
"""

from __future__ import annotations

import dataclasses
import logging

from mpi4py import MPI

import numpy as np

from ..errors import SolverStopped
from .solver import NewtonResult

__all__ = ["DissipationPath", "PathSettings", "StepOutcome"]

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class PathSettings:
    """Step control of :class:`DissipationPath` (lengths in m, energies in J per unit
    thickness of a 2D problem, J in 3D)."""

    initial_step: float
    max_step: float
    min_step: float
    release_cap: float
    switch_release: float
    target_iterations: int = 4
    #: an attempt is cut once it has taken this many iterations more than the target
    #: (at most ``max_iterations``): the rare one that converges later saves less than
    #: the failures that go on cost
    attempt_margin: int = 6
    max_iterations: int = 40
    growth: float = 1.25
    #: growth of a quick step back to the size of the last step that needed cuts
    recovery: float = 2.0
    cut: float = 0.5
    #: a dissipation step whose grip moves more than this times the largest of its last
    #: five has left the path
    grip_jump: float = 4.0
    #: cuts of one step after which it ends in an unstable jump (if something snaps)
    max_cuts: int = 12
    #: cuts of a step's patient retry (from its start, longer attempts) before the jump
    patient_cuts: int = 4

    def __post_init__(self):
        if not (0 < self.min_step <= self.initial_step <= self.max_step):
            raise ValueError(f"PathSettings: need 0 < min_step <= initial_step <= max_step, "
                             f"got {self}")
        if not (1 <= self.patient_cuts <= self.max_cuts):
            raise ValueError(f"PathSettings: need 1 <= patient_cuts <= max_cuts, got {self}")
        if not (1 <= self.growth <= self.recovery):
            raise ValueError(f"PathSettings: need 1 <= growth <= recovery, got {self}")
        if not (0 < self.switch_release < self.release_cap):
            raise ValueError(f"PathSettings: need 0 < switch_release < release_cap, got {self}")

    @property
    def attempt_limit(self) -> int:
        """Newton iterations of an attempt before it is cut."""
        return min(self.max_iterations, self.target_iterations + self.attempt_margin)

    @property
    def dissipation_floor(self) -> float:
        """The smallest dissipation step: below it nothing worth steering releases."""
        return 1e-2 * self.switch_release


@dataclasses.dataclass
class StepOutcome:
    """A converged step: its control, size, Newton result (iterations of every attempt,
    failed ones included), cuts and the energy its damage released."""

    mode: str
    size: float
    result: NewtonResult
    cuts: int
    released: float


class DissipationPath:
    """Steps of a :class:`~fenics_triad.solver.BorderedNewton` (implicit scheme) along the
    equilibrium path, from opening control to dissipation control and back as needed.

    Call :meth:`step` for the next converged state (the history not yet committed: the
    caller books the step, then calls :meth:`accepted`)."""

    def __init__(self, solver, settings: PathSettings, perturb=None):
        if solver.p.scheme != "implicit":
            raise ValueError("dissipation control needs the implicit scheme")
        if solver.p.has_history and solver.p.release_form is None:
            raise ValueError("dissipation control needs the problem's release forms "
                             "(TriadProblem(..., release=True))")
        self.solver, self.problem, self.settings = solver, solver.p, settings
        # perturb(): break the specimen's symmetry at the current state (a branch choice)
        self.perturb = perturb
        self.mode = "opening" if solver.c is not None else "grip"
        self.sizes = {"opening": settings.initial_step, "grip": settings.initial_step,
                      "dissipation": settings.switch_release}
        self.last_opening = settings.initial_step  # the last positive opening increment
        self._trail: list[tuple[np.ndarray, float, float]] = []  # dissipation steps
        self._travel: list[float] = []  # grip positions of recent steps
        # patient: attempts run to max_iterations, not attempt_limit (a hard stretch)
        self._patient = False
        # the size of the last dissipation step that converged after cuts: quick steps
        # grow back to it by up to settings.recovery
        self._recover = 0.0

    # -- the controller's state (checkpoints) ------------------------------------------
    def state(self) -> dict:
        """JSON-able controller state (the predictor's trail goes with the arrays)."""
        return dict(mode=self.mode, sizes=dict(self.sizes), last_opening=self.last_opening,
                    travel=list(self._travel), patient=self._patient,
                    recover=self._recover,
                    trail_sizes=[t[2] for t in self._trail],
                    trail_lams=[t[1] for t in self._trail])

    def trail_arrays(self) -> dict:
        """The last dissipation steps' unknowns, for a checkpoint (see :meth:`restore`)."""
        return {f"trail{k}": t[0] for k, t in enumerate(self._trail)}

    def restore(self, state: dict, arrays: dict) -> None:
        """Take up the controller's state and trail as a checkpoint kept them."""
        self.mode, self.sizes = state["mode"], dict(state["sizes"])
        self.last_opening, self._travel = state["last_opening"], list(state["travel"])
        self._patient = bool(state.get("patient", False))
        self._recover = float(state.get("recover", 0.0))
        self._trail = [(np.asarray(arrays[f"trail{k}"]), lam, size) for k, (lam, size)
                       in enumerate(zip(state["trail_lams"], state["trail_sizes"]))]

    @property
    def attempt_limit(self) -> int:
        """Newton iterations of an attempt before it is cut: the settings'
        ``attempt_limit``, or ``max_iterations`` along a hard stretch of the path (from
        a step that found no state within the former to one that converges within it
        at its first attempt)."""
        st = self.settings
        return st.max_iterations if self._patient else st.attempt_limit

    def to_grip(self, step: float) -> None:
        """Go on under grip control with steps from ``step`` (the tail)."""
        self.mode, self.sizes["grip"] = "grip", step
        self._trail.clear()

    # -- steps -------------------------------------------------------------------------
    def step(self) -> StepOutcome:
        """Solve the next step, cutting until it converges.

        Raises SolverStopped when no control finds the next state: the grip step below
        ``min_step``, or opening and dissipation control handing over to each other more
        than three times."""
        problem, solver, st = self.problem, self.solver, self.settings
        (w_n, lam_n), c_n = solver.state(), solver.opening()
        entry = (self.mode, dict(self.sizes))
        cuts, spent, perturbed, handovers, held = 0, 0, False, 0, False
        jump_tried = False
        max_cuts = st.max_cuts  # patient_cuts once the step is retried patiently
        # the step's counters as its patient retry begins them
        retry = (0, False, 0, False, False, False, st.patient_cuts)
        # an opening step refused for its release, after which dissipation control found
        # no state either: the refused step is taken after all (a converged state, not
        # a jump), coarser than release_cap
        refused_release = False
        while True:
            mode, size = self.mode, self.sizes[self.mode]
            if mode == "dissipation":
                self._predict(size, w_n, lam_n)
            if perturbed:
                self.perturb()
            target = {"opening": c_n + size, "grip": lam_n + size, "dissipation": size}[mode]
            # points that cycle between loading and unloading are held at kappa_n under
            # dissipation control, and under the others once a solve of the step failed
            hold = held or mode == "dissipation"
            res = solver.solve(target, mode, max_iterations=self.attempt_limit, hold=hold)
            spent += res.iterations
            released = solver.released() if res.converged and problem.has_history else 0.0
            refused = False
            if res.converged:
                waive = refused_release and handovers >= 2
                res.reason = self._refusal(mode, size, lam_n, released, waive)
                res.converged, refused = not res.reason, bool(res.reason)
                refused_release |= mode == "opening" and refused
            if res.converged:
                problem.update()
                res.iterations = spent
                return StepOutcome(mode, size, res, cuts, released)
            solver.set_state(w_n, lam_n)
            if not hold and problem.has_history and not refused:
                # Newton did not converge: again at the same size, the points that cycle
                # held (HistoryBounds), and so for the rest of the step
                held = True
                log.debug("%s step %.3g failed (%s): again with cycling points held", mode,
                          size, res.reason)
                continue
            if mode == "dissipation" and self.perturb is not None and not perturbed:
                # at a symmetric state (two crack tips alike) K is singular in the mode
                # that lets one tip go first, and Newton cycles between the two; from a
                # state nudged out of symmetry it takes one branch (the same on any
                # partition: the nudge is a function of position)
                perturbed = True
                log.debug("dissipation step %.3g failed (%s): again from a nudged state",
                          size, res.reason)
                continue
            perturbed = False
            cuts += 1
            self.sizes[mode] = size * st.cut
            log.debug("%s step %.3g cut (%s)", mode, size, res.reason)
            if cuts >= st.max_cuts and not jump_tried and not self._patient:
                self._be_patient(entry)  # before the jump
                cuts, perturbed, handovers, held, refused_release, jump_tried, max_cuts = retry
                continue
            if cuts >= max_cuts and not jump_tried:
                # a snap that traced steps resolve takes a few cuts to reach; one that
                # none resolves would take every size and both controls down to their
                # floors before the jump
                jump_tried = True
                out = self._jump(w_n, lam_n, spent, cuts)
                if out is not None:
                    return self._after_jump(out)
            handover = self._handover(mode, res.reason)
            if handover is None:
                continue
            handovers += 1
            if (handover == "stop" or handovers > 3) and not self._patient:
                self._be_patient(entry)  # before the stop
                cuts, perturbed, handovers, held, refused_release, jump_tried, max_cuts = retry
                continue
            if handover == "stop" or handovers > 3:
                out = None if jump_tried else self._jump(w_n, lam_n, spent, cuts)
                if out is None:
                    raise SolverStopped(f"{mode} step below its smallest size ({res.reason};"
                                        f" {handovers} changes of control in the step)")
                return self._after_jump(out)
            self.mode = handover

    def _be_patient(self, entry) -> None:
        """No state found with attempts cut at ``attempt_limit``: the step again from its
        start (``entry``: the control and sizes it began with), each attempt taken to
        ``max_iterations``, before the jump or the stop. Near a kink Newton can cycle
        about the tolerance for more iterations than the limit before it leaves."""
        st = self.settings
        log.info("no control finds the next state within %d iterations an attempt: "
                 "again with %d", st.attempt_limit, st.max_iterations)
        self._patient = True
        self.mode, self.sizes = entry[0], dict(entry[1])

    def _after_jump(self, out: StepOutcome) -> StepOutcome:
        self.mode = "dissipation" if self.solver.c is not None else "grip"
        self.sizes["dissipation"] = self.settings.switch_release
        return out

    def _jump(self, w_n, lam_n, spent, cuts, passes: int = 60,
              tolerance: float = 1e-3) -> StepOutcome | None:
        """The last resort where no control finds the next state: at the grip's place,
        fixed-point passes (the history held in each solve, then raised to the drive of
        its state) until damage changes by at most ``tolerance``: a snap that no step
        resolves, which the caller books as an unstable jump (what it releases is
        dissipated). None if a pass fails."""
        problem, solver = self.problem, self.solver
        solver.set_state(w_n, lam_n)
        history = problem.kappa_old.x.array.copy()
        omega = start = problem.damage_values(history)
        for _ in range(passes):
            res = solver.solve(lam_n, "grip", max_iterations=self.attempt_limit,
                          history=history)
            spent += res.iterations
            if not res.converged:
                solver.set_state(w_n, lam_n)
                return None
            history = np.maximum(history, problem.drive_values())
            new = problem.damage_values(history)
            change = problem.mesh.comm.allreduce(float(np.abs(new - omega).max(initial=0.0)),
                                           op=MPI.MAX)
            omega = new
            if change <= tolerance:
                break
        grown = problem.mesh.comm.allreduce(float(np.abs(omega - start).max(initial=0.0)),
                                            op=MPI.MAX)
        if grown <= tolerance:  # nothing snaps here: the passes cannot take the path on
            solver.set_state(w_n, lam_n)
            return None
        # the state is in equilibrium with the last pass's history, which is committed
        problem.fix_history(history)
        problem.update()
        res.iterations = spent
        log.warning("an unstable jump at grip %.4g m (%d passes)", lam_n, _ + 1)
        released = solver.released() if problem.release_form else 0.0
        return StepOutcome("jump", 0.0, res, cuts, released)

    def _handover(self, mode: str, reason: str) -> str | None:
        """The control to go on with after a cut (None: the same; "stop": none)."""
        st, size = self.settings, self.sizes[mode]
        if mode == "dissipation" and size < st.dissipation_floor:
            # nothing releases nearby: an arrested crack reloads elastically
            if self.solver.c is None:
                return "stop"
            self._reload()
            return "opening"
        if mode == "opening" and ("released" in reason or size < max(
                st.min_step, 1e-3 * self.last_opening)):
            # the opening snaps back (or releases too much at once): the release steers
            self.sizes["dissipation"] = st.release_cap if "released" in reason \
                else st.switch_release
            return "dissipation"
        if mode == "grip" and size < st.min_step:
            return "stop"
        return None

    def _reload(self) -> None:
        """Opening control's next size where dissipation control gives way at its floor
        (an arrested crack reloads): the last opening increment."""
        self.sizes["opening"] = max(self.last_opening, self.settings.min_step)

    def _refusal(self, mode, size, lam_n, released, waive_release=False) -> str:
        """Why a converged step is not taken ("" if it is). ``waive_release``: an opening
        step may release more than ``release_cap``."""
        st = self.settings
        if mode == "opening" and released > st.release_cap:
            if not waive_release:
                return f"the opening step released {released:.3g} > release_cap"
            log.info("an opening step releasing %.3g (%.3gx release_cap) taken: dissipation "
                     "control found no state from here", released, released / st.release_cap)
        if mode == "dissipation" and self._travel and size > 2 * st.switch_release:
            recent = np.abs(np.diff(self._travel[-6:]))
            jump = abs(self.solver.lam - lam_n)
            if recent.size and jump > st.grip_jump * recent.max() + 1e-12:
                return f"the grip jumped by {jump:.3g} m (another branch)"
        return ""

    def _predict(self, size, w_n, lam_n) -> None:
        """(w, lambda) extrapolated from the last two dissipation steps (kept where the
        prediction inverts no intact cell)."""
        if len(self._trail) < 2:
            return
        (w1, lam1, size1), (w0, lam0, _) = self._trail[-1], self._trail[-2]
        ratio = size / size1
        self.solver.set_state(w1 + ratio * (w1 - w0), lam1 + ratio * (lam1 - lam0))
        if not self.problem.min_jacobian() > 0:
            self.solver.set_state(w_n, lam_n)

    def accepted(self, outcome: StepOutcome, opening_increment: float) -> None:
        """After the caller committed the step: the next step's control and size."""
        st = self.settings
        log.debug("%s step %.3g taken: %d iterations, %d cuts, released %.3g, mismatch %.2g",
                  outcome.mode, outcome.size, outcome.result.iterations, outcome.cuts,
                  outcome.released, outcome.result.history_mismatch)
        self._travel = (self._travel + [self.solver.lam])[-7:]
        mode, n = outcome.mode, outcome.result.iterations
        if self._patient and outcome.cuts == 0 and n <= st.attempt_limit:
            self._patient = False  # the hard stretch is behind
        if mode == "jump":
            self._trail.clear()
            return
        if mode == "dissipation":
            self._trail = (self._trail + [(*self.solver.state(), outcome.size)])[-2:]
            if opening_increment > 0:
                self.last_opening = opening_increment
            factor = min(max(0.5 ** ((n - st.target_iterations) / 4), st.cut), st.growth)
            if outcome.cuts:
                self._recover = outcome.size
            elif n < st.target_iterations and outcome.size < self._recover:
                factor = min(st.recovery, self._recover / outcome.size)
            elif n > st.target_iterations:
                self._recover = 0.0  # a harder stretch: the usual rule from here
            self.sizes[mode] = min(outcome.size * factor, st.release_cap)
            drift = outcome.cuts == 0 and n <= st.target_iterations + 1
            if drift and self.sizes[mode] < st.dissipation_floor and self.solver.c is not None:
                # drifted to dissipation control's floor by steps that converge just over
                # the target: nothing worth steering releases, as where a cut reaches it
                # (_handover); else the steps shrink on to round-off. Steps that struggle
                # are a snap under way, which dissipation control is there to trace.
                self.mode = "opening"
                self._reload()
                log.debug("dissipation step below its floor: opening control")
            return
        self._trail.clear()
        if mode == "opening":
            self.last_opening = outcome.size
            if outcome.released > st.switch_release:
                self.mode = "dissipation"
                self.sizes["dissipation"] = min(outcome.released, st.release_cap)
                log.info("dissipation control from here (the step released %.3g)",
                         outcome.released)
                return
        self.sizes[mode] = min(outcome.size * 1.5, st.max_step)
