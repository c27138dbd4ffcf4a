"""Route timing by shooting through the planning model."""

from dataclasses import replace

import torch

from models.dynamics.macros import macro_set
from models.surrogate.checkpoint import physics_only_model
from services.domain import Mission
from services.planning.engine import PlanEvaluator, pad
from services.planning.geometric import geometric_candidates
from services.planning.optimizer import DEFAULT
from services.planning.planner import plan_mission, start_state
from services.planning.shooting import closest_approach, shot_candidates


def test_closest_approach_reads_only_after_the_turn() -> None:
    t = torch.arange(11, dtype=torch.float32)
    track = torch.stack((t, torch.zeros_like(t)), -1)  # 1 m per tick along x
    pos = torch.stack((track, track.flip(0)))  # (2, 11, 2): out and back
    target = torch.tensor([[4.0, 3.0], [2.0, 0.0]])
    tick, miss = closest_approach(pos, target, torch.tensor([0.0, 9.5]))
    assert tick.tolist() == [4, 10]  # the second track passed x = 2 at tick 8, before 9.5
    assert torch.allclose(miss, torch.tensor([3.0, 2.0]))


def _ends(model, m: Mission, skeletons) -> torch.Tensor:
    """Predicted goal distances ``(N,)`` of skeletons at their own durations."""
    ms = macro_set(m.platform)
    ev = PlanEvaluator(model, m, start_state(model, m))
    idx = [[ms.index(s.macro) for s in sk.steps] for sk in skeletons]
    with torch.no_grad():
        return ev.evaluate(pad(idx, [sk.durations for sk in skeletons], ev.dtype)).d_goal


def test_shooting_crabs_into_a_cross_current_and_ends_at_the_goal() -> None:
    m = Mission.model_validate(
        {
            "platform": "asv",
            "start": [0, 0, 0],
            "goal": [20, 0],
            "environment": {"current_ned": [0.0, 0.15, 0.0]},
        }
    )
    model = physics_only_model("asv")
    shot = shot_candidates(PlanEvaluator(model, m, start_state(model, m)), m)
    assert len(shot) == 1 and shot[0].source == "shot"
    sk = shot[0]
    # the current sets to the east (+y): the hull heads west of the goal's bearing
    assert sk.steps[0].macro == "turn_left" and sk.steps[0].duration > 0.3
    nominal = geometric_candidates(m)
    d_shot, d_nominal = _ends(model, m, shot), _ends(model, m, nominal)
    assert float(d_nominal[0]) > 2.0  # the nominal leg drifts ~0.15 m/s x 26 s east
    # before any optimizer phase; most of what is left is the 3 s settle after the plan (the
    # hull coasts on and the current sets it 0.45 m east), which shooting does not aim for
    assert float(d_shot[0]) < 1.0
    # the geometric layout: segments around correction pairs, the approach, the final fix
    assert sk.macros[-3:] == ["turn_left", "turn_right", "move_forward"]
    assert sk.durations[-3:] == [0.0, 0.0, 0.0]
    assert sk.macros[1:] == nominal[0].macros  # the turn first, then the same steps


def test_shooting_passes_every_waypoint_of_a_route_around_a_box() -> None:
    from services.planning.shooting import shoot_routes
    from services.routes import routes

    m = Mission.model_validate(
        {
            "platform": "asv",
            "start": [0, 0, 0],
            "goal": [24, 0],
            "boxes": [{"center": [12, 0], "half": [2, 2]}],
            "environment": {"current_ned": [0.05, 0.1, 0.0]},
        }
    )
    model = physics_only_model("asv")
    ev = PlanEvaluator(model, m, start_state(model, m))
    rts = routes(m)
    legs = shoot_routes(ev, rts)
    assert [len(lg) for lg in legs] == [len(rt) - 1 for rt in rts]
    # replay each route leg by leg: every forward hold ends within 0.3 m of its waypoint
    ms = macro_set("asv")
    for rt, route_legs in zip(rts, legs, strict=True):
        x = ev.x0
        for (turn, turn_s, fwd_s), q in zip(route_legs, rt[1:], strict=True):
            b = pad([[ms.index(turn), ms.index("move_forward")]], [[turn_s, fwd_s]], ev.dtype)
            with torch.no_grad():
                traj, _ = ev.rollout(b, x0=x[None])
            x = traj[0, round((turn_s + fwd_s) / ev.dt)]
            assert (x[:2] - torch.tensor(q)).norm() < 0.3


def test_optimizing_planners_start_from_shot_skeletons_and_the_ablations_do_not() -> None:
    m = Mission.model_validate(
        {
            "platform": "asv",
            "start": [0, 0, 0],
            "goal": [12, 0],
            "environment": {"current_ned": [0.0, 0.1, 0.0]},
        }
    )
    model = physics_only_model("asv")
    draft = replace(DEFAULT, max_cd_rounds=1, adam_iters=1)
    shot = plan_mission(m, "gradient", model, params=draft)
    assert [c["source"] for c in shot.candidates] == ["shot"]
    for planner in ("uniform", "no_wm"):  # phase 1 only / no world model: nominal durations
        res = plan_mission(m, planner, model)
        assert [c["source"] for c in res.candidates] == ["geometric"]
        assert shot.d_goal_m < res.d_goal_m


def test_auv_shooting_changes_depth_first_and_crabs_into_a_cross_current() -> None:
    m = Mission.model_validate(
        {
            "platform": "auv",
            "start": [0, 0, 2, 0, 0, 0],
            "goal": [16, 0, 6],
            "environment": {"current_ned": [0.0, 0.1, 0.0]},
        }
    )
    model = physics_only_model("auv")
    ev = PlanEvaluator(model, m, start_state(model, m))
    shot = shot_candidates(ev, m)
    assert [sk.source for sk in shot] == ["shot", "geometric", "geometric_holonomic"]
    sk = shot[0]
    assert sk.steps[0].macro == "descend"
    # the current sets to the east (+y): the vehicle heads west of the goal's bearing
    assert sk.steps[1].macro == "turn_left" and sk.steps[1].duration > 0.2
    ms = macro_set("auv")
    one = pad([[ms.index("descend")]], [[sk.steps[0].duration]], ev.dtype)
    with torch.no_grad():  # the depth step alone settles within 0.1 m of the goal's depth
        settled = ev.rollout(one)[0][0, -1, model.vehicle.pos_idx[2]]
    assert abs(float(settled) - 6.0) < 0.1
    nominal = geometric_candidates(m)  # the turn-forward one first
    assert nominal[0].source == "geometric" and shot[1:] == nominal
    d_shot, d_nominal = _ends(model, m, shot[:1]), _ends(model, m, nominal[:1])
    assert float(d_nominal[0]) > 2.0 and float(d_shot[0]) < 1.0
    assert sk.macros[2:] == nominal[0].macros[1:]  # the same layout after the depth step
