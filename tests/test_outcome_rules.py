"""The outcome rules as pure functions (envs.outcome): each label from the measurements alone."""

import math

from envs.outcome import AfterHold, Outcome, approach_verdict, hold_verdict

TARGET = 0


def end(**kw) -> AfterHold:
    base = dict(target=TARGET, height=0.12, target_in_gripper=True, pads_touch_at_end=frozenset({TARGET}), lifted=(TARGET,),
                closed_on_target=True, closed_on_other=False, ever_held_target=True, held_steps=100, steps=100,
                opening_after_close=0.05)
    base.update(kw)
    return AfterHold(**base)


def test_a_pushed_or_tilted_target_is_a_collision_and_says_whether_a_neighbour_was_hit_first():
    assert approach_verdict(0.005, 0.1, 0.02, math.radians(20)) is None
    outcome, detail = approach_verdict(0.031, 0.0, 0.02, math.radians(20))
    assert outcome == Outcome.COLLISION and detail == "target pushed 31 mm, tilted 0 deg"
    outcome, detail = approach_verdict(0.0, math.radians(45), 0.02, math.radians(20), touched_neighbour=True)
    assert detail == "target pushed 0 mm, tilted 45 deg (the gripper hit a neighbour first)"


def test_the_hold_decides_success_wrong_object_slipped_and_missed_in_that_order():
    assert hold_verdict(end(), 0.1) == (Outcome.SUCCESS, "", ())
    # up but not in the gripper (balanced on a finger, say): not a success
    assert hold_verdict(end(target_in_gripper=False), 0.1)[0] == Outcome.SLIPPED
    # another object lifted beside the target: wrong_object, naming it
    outcome, detail, held = hold_verdict(end(height=0.02, lifted=(2,), pads_touch_at_end=frozenset({TARGET, 2})), 0.1)
    assert outcome == Outcome.WRONG_OBJECT and detail == "held [2]" and held == (2,)
    # the pads closed on a neighbour alone
    outcome, _, held = hold_verdict(end(height=0.0, lifted=(), closed_on_target=False, closed_on_other=True,
                                        pads_touch_at_end=frozenset({3}), ever_held_target=False), 0.1)
    assert outcome == Outcome.WRONG_OBJECT and held == (3,)
    outcome, detail, _ = hold_verdict(end(height=0.004, lifted=(), held_steps=40), 0.1)
    assert outcome == Outcome.SLIPPED and detail == "target 4 mm above rest at the end, held 40/100 hold steps"
    outcome, detail, _ = hold_verdict(end(height=0.0, lifted=(), closed_on_target=False, ever_held_target=False,
                                          pads_touch_at_end=frozenset(), opening_after_close=0.0012), 0.1)
    assert outcome == Outcome.MISSED and detail == "closed to 1 mm on nothing"
