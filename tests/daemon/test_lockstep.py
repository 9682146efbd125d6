"""The daemon's lock-step pieces without sockets: the participant's answers and a worker
whose plans come due their budget of simulation time after their request."""

from __future__ import annotations

from stealth_onboard.clock import SteppedClock
from stealth_onboard.daemon.lockstep import LockstepWorker
from stealth_onboard.daemon.planner_worker import PlannerWorker, PlanRequest
from stealth_onboard.link.lockstep import LockstepParticipant
from stealth_onboard.link.messages import LockstepDone, LockstepStep
from tests.daemon._planner_standins import Toy, toy_problem


def test_participant_sets_the_clock_and_answers_each_step_once_then_again_if_asked():
    clock, sent = SteppedClock(), []
    p = LockstepParticipant(clock, sent.append)
    p.on_step(LockstepStep(time_usec=-2_500_000, step=0, src_system=1, src_component=1))
    assert clock.now() == -2.5 and p.open.step == 0 and not sent
    p.on_step(LockstepStep(time_usec=-2_500_000, step=0, src_system=1, src_component=1))
    assert not sent  # the open step repeated: still worked on, not answered
    p.finish()
    assert sent == [LockstepDone(step=0, target_system=1, target_component=1)]
    p.on_step(LockstepStep(time_usec=-2_500_000, step=0, src_system=1, src_component=1))
    assert len(sent) == 2 and p.open is None  # answered before: the DONE was lost
    p.on_step(LockstepStep(time_usec=100_000, step=1, src_system=1, src_component=1))
    assert clock.now() == 0.1 and p.open.step == 1 and p.steps == 1


def test_a_plan_comes_due_its_charge_after_its_request():
    clock = SteppedClock()
    clock.set(10.0)
    with PlannerWorker(Toy(), 0.2) as inner:
        w = LockstepWorker(inner, clock.now, charge_s=0.2)
        w.submit(PlanRequest.of(toy_problem(0.0), request_s=10.0))
        w.settle()  # answered (wall), but not due in simulation time
        assert w.busy and not w.ready() and w.poll() is None
        w.submit(PlanRequest.of(toy_problem(0.0, picture_id=1), request_s=10.1))  # waits
        clock.set(10.19)
        assert not w.ready()
        clock.set(10.2)
        out = w.poll()
        assert out is not None and out.picture_id == 0 and out.request_s == 10.0
        w.settle()  # the waiting request was sent when the first came due
        clock.set(10.39)
        assert not w.ready()
        clock.set(10.4)
        out = w.poll()
        assert out is not None and out.picture_id == 1 and not w.busy


def test_the_simulation_moves_on_while_planning_up_to_the_plans_due_time():
    """Before its due time a plan in progress is not waited for (the other participants'
    steps overlap the planning); at that time ready() waits for the answer, so the cycle gets
    it at the same simulation time whatever the machine's speed."""
    clock = SteppedClock()
    clock.set(10.0)
    with PlannerWorker(Toy(), 0.2) as inner:  # plans until its 0.2 s deadline (t0_s > 0)
        w = LockstepWorker(inner, clock.now, charge_s=0.2)
        w.submit(PlanRequest.of(toy_problem(1.0), request_s=10.0))
        clock.set(10.1)
        assert not w.ready() and w._in_flight  # not due: not waited for
        clock.set(10.2)
        assert w.ready()  # due: waited for
        out = w.poll()
        assert out is not None and out.request_s == 10.0 and not w.busy
