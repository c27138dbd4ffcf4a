"""Cost field, engine, optimizer (batched vs reference), guard, geometric candidates."""

from dataclasses import replace
from types import SimpleNamespace

import pytest
import torch

from models.dynamics.macros import macro_set
from models.surrogate.checkpoint import physics_only_model
from services.domain import Mission, Skeleton, Step
from services.planning.cost import collision_field
from services.planning.engine import (
    Batch,
    PlanEvaluator,
    _compiled,
    pad,
    score_positions,
    tick_commands_of,
    warm_up_cost,
)
from services.planning.geometric import geometric_candidates
from services.planning.optimizer import (
    DEFAULT,
    _mask,
    central_gradient,
    optimize,
    phase1,
    phase3,
)
from services.planning.planner import bounded_horizon, start_state
from services.planning.reference import optimize_reference, uniform_one
from services.planning.replan import guard, guard_threshold
from services.scenarios import all_missions

ADAM_2 = replace(DEFAULT, adam_iters=2)  # a short phase 3


def test_collision_field_inside_face_outside() -> None:
    c = torch.tensor([[0.0, 0.0]])
    h = torch.tensor([[1.0, 2.0]])
    p = torch.tensor([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [0.0, 2.0]])
    phi = collision_field(p, c, h)
    assert phi[0] > 0.99 and abs(phi[1] - 0.5) < 0.01 and phi[2] < 1e-8 and abs(phi[3] - 0.5) < 0.01


def test_score_positions_component_major_matches_per_candidate_sums() -> None:
    """``score_positions`` reads ``(D, T + 1, B)``; each candidate's terms equal a direct sum
    over its own ``(T + 1, D)`` path (interpolated end, partial last segment)."""
    g = torch.Generator().manual_seed(3)
    B, T, D = 4, 30, 3
    P = (torch.randn(B, T + 1, D, generator=g, dtype=torch.float64) * 0.3).cumsum(1)
    t_eval = torch.tensor([5.5, 12.0, 29.25, 40.0], dtype=torch.float64)  # last: past the end
    goal = torch.tensor([1.0, -0.5, 0.2], dtype=torch.float64)
    centers = torch.tensor([[0.5, 0.0, 0.0], [-1.0, 1.0, 0.5]], dtype=torch.float64)
    halves = torch.tensor([[0.6, 0.6, 0.6], [0.4, 0.8, 0.3]], dtype=torch.float64)
    d_goal, path, coll, final = score_positions(P.permute(2, 1, 0), t_eval, goal, centers, halves)
    for b in range(B):
        te = min(float(t_eval[b]), T - 1e-6)
        i, frac = int(te), te - int(te)
        end = P[b, i] * (1 - frac) + P[b, i + 1] * frac
        share = [min(max(te - t, 0.0), 1.0) for t in range(T)]
        seg = [float((P[b, t + 1] - P[b, t]).norm()) for t in range(T)]
        phi = collision_field(P[b, 1:], centers, halves)
        assert torch.allclose(final[b], end)
        assert abs(float(d_goal[b]) - float((end - goal).norm())) < 1e-12
        assert abs(float(path[b]) - sum(w * s for w, s in zip(share, seg, strict=True))) < 1e-12
        assert (
            abs(float(coll[b]) - sum(w * float(f) for w, f in zip(share, phi, strict=True))) < 1e-12
        )
    assert float(coll.max()) > 1e-3  # some path enters a box: the field is exercised


def test_after_warm_up_the_compiled_cost_never_recompiles_in_a_plan() -> None:
    """``warm_up_cost`` compiles every graph of the compiled cost a plan can meet: after it, for
    both platforms' position dimensions in one process (dynamo's default limit of 8 graphs per
    function would run the second platform's zero-box graphs eager), a box count equal to D,
    zero boxes, and horizons either side of inductor's 4096-term sum threshold run without a
    recompile (dynamo raises on one), and agree with eager."""
    torch._dynamo.reset()
    f = _compiled(score_positions)
    with torch._dynamo.config.patch(fail_on_recompile_limit_hit=True):  # else: eager, silently
        for dim in (2, 3):
            warm_up_cost(dim, torch.float32)
    g = torch.Generator().manual_seed(5)
    with torch.no_grad(), torch._dynamo.config.patch(error_on_recompile=True):
        for dim in (2, 3):
            for boxes, T, B in (
                (dim, 200, 5),
                (0, 50, 2),
                (3, 5000, 9),
                (0, 4500, 3),
                (1, 700, 64),
            ):
                P = (torch.randn(dim, T + 1, B, generator=g) * 0.3).cumsum(1)
                t_eval = torch.rand(B, generator=g) * T
                centers = torch.randn(boxes, dim, generator=g)
                halves = torch.rand(boxes, dim, generator=g) + 0.5
                args = (P, t_eval, torch.randn(dim, generator=g), centers, halves)
                for got, want in zip(f(*args), score_positions(*args), strict=True):
                    assert torch.allclose(got, want, rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize(
    ("warm", "new", "hs", "ok"),
    [
        (10.0, 5.0, 0.5, True),
        (10.0, 4.99, 0.5, False),
        (10.0, 7.0, 1.2, True),
        (10.0, 6.99, 1.2, False),
        (10.0, 6.0, 1.0, True),
    ],
)
def test_guard_thresholds(warm: float, new: float, hs: float, ok: bool) -> None:
    accepted, reason, thr = guard(warm, new, hs)
    assert accepted is ok
    assert thr == (0.7 if hs > 1.0 else 0.5) == guard_threshold(hs)
    assert ("collapsed" in reason) is (not ok)


def test_asv_candidates_never_sway() -> None:
    for m in all_missions("asv"):
        for sk in geometric_candidates(m):
            assert not any("sway" in s for s in sk.macros), m.name
            sk.validate_for("asv")


def test_an_llm_skeleton_longer_than_the_routes_is_scaled_to_their_horizon() -> None:
    m = next(m for m in all_missions("asv") if m.name == "avoid_tower")
    routes = geometric_candidates(m)
    longest = max(sum(r.durations) for r in routes)
    rambling = Skeleton(
        steps=[Step(macro=mc, duration=100.0) for mc in ["move_forward", "turn_left"] * 6],
        source="llm",
    )
    out = bounded_horizon(rambling, routes)
    assert out.source == "llm" and out.macros == rambling.macros
    assert sum(out.durations) == pytest.approx(1.5 * longest)
    assert len(set(out.durations)) == 1  # scaled uniformly: the proportions are the LLM's
    short = Skeleton(steps=[Step(macro="move_forward", duration=5.0)], source="llm")
    assert bounded_horizon(short, routes) is short


def test_engine_commands_integrate_to_the_durations() -> None:
    m = Mission.model_validate({"platform": "asv", "start": [0, 0, 0], "goal": [6, 0]})
    model = physics_only_model("asv")
    ev = PlanEvaluator(model, m, model.vehicle.rest_state(torch.zeros(1, 3))[0])
    for d in (1.23, 0.05, 2.0):
        a = ev.actions(Batch(torch.tensor([[1]]), torch.tensor([[d]])), 40)[0]  # (T, A)
        e = ev.commands[1] - ev.hold
        on_time = ((a - ev.hold) @ e / (e @ e)).sum() * ev.dt
        assert torch.isclose(on_time, torch.tensor(d), atol=1e-5)


def _dense_tick_commands(commands, hold, idx, d, T, dt):
    """Every step weighted at every tick: the definition ``tick_commands`` computes sparsely."""
    d = d.clamp(min=0.0)
    ends = d.cumsum(-1)
    t0 = torch.arange(T, dtype=d.dtype) * dt
    w = torch.minimum(ends[..., None], t0 + dt) - torch.maximum((ends - d)[..., None], t0)
    w = w.clamp(min=0.0) / dt  # (B, K, T)
    a = torch.einsum("bkt,bka->bta", w, commands[idx])
    return a + (1.0 - w.sum(1)).clamp(min=0.0)[..., None] * hold


def test_tick_commands_equal_every_step_weighted_at_every_tick() -> None:
    """Zero-length, sub-tick and tick-aligned steps, a plan that ends before the horizon and
    one that runs past it: same commands and the same gradient as the dense definition."""
    g = torch.Generator().manual_seed(21)
    commands = torch.rand(9, 8, generator=g, dtype=torch.float64) * 2 - 1
    hold = commands[0]
    idx = torch.randint(9, (6, 7), generator=g)
    d = torch.rand(6, 7, generator=g, dtype=torch.float64) * 6
    d[:, 2], d[:, 4] = 0.0, 0.04  # zero-length, inside one tick
    d[:, 5] = torch.tensor([0.1, 0.3, 1.0, 2.5, 0.7, 0.2], dtype=torch.float64)  # tick-aligned
    d[0] = 0.0
    d[1, :3] = 0.1  # three steps ending exactly on consecutive ticks
    d[5] *= 8  # runs past the horizon
    T, dt = 300, 0.1
    p = d.clone().requires_grad_(True)
    q = d.clone().requires_grad_(True)
    sparse = tick_commands_of(commands, hold, idx, p, T, dt)
    dense = _dense_tick_commands(commands, hold, idx, q, T, dt)
    assert torch.allclose(sparse, dense, atol=1e-12, rtol=0.0)
    probe = torch.rand(sparse.shape, generator=g, dtype=torch.float64)
    (sparse * probe).sum().backward()
    (dense * probe).sum().backward()
    assert q.grad.abs().sum() > 0
    assert torch.allclose(p.grad, q.grad, atol=1e-10, rtol=0.0)


def test_cost_gradient_reaches_the_durations() -> None:
    m = Mission.model_validate({"platform": "asv", "start": [0, 0, 0], "goal": [6, 0]})
    model = physics_only_model("asv")
    ev = PlanEvaluator(model, m, model.vehicle.rest_state(torch.zeros(1, 3))[0], settle_s=1.0)
    d = torch.tensor([[3.0]], requires_grad=True)
    ev.evaluate(Batch(torch.tensor([[1]]), d)).J.sum().backward()
    assert d.grad is not None and d.grad.item() < 0  # driving longer gets closer to the goal


def test_batched_optimizer_matches_the_reference(monkeypatch) -> None:
    from services.planning import optimizer

    # two phase-2 rounds, each moving a skeleton (the cap ends phase 2, checked below): the
    # sequential oracle is one eager rollout per candidate, so 40 rounds cost minutes
    two_rounds = replace(optimizer.DEFAULT, max_cd_rounds=2)
    m = Mission.model_validate({"platform": "asv", "start": [0, 0, 0], "goal": [3, 1]})
    model = physics_only_model("asv")
    x0 = model.vehicle.rest_state(torch.zeros(1, 3))[0]
    skels = [[3, 1], [1, 4, 1]]  # [turn_left, fwd], [fwd, turn_right, fwd]
    nominal = [[0.6, 2.5], [1.8, 0.5, 1.8]]
    ev = PlanEvaluator(model, m, x0, settle_s=1.0)
    res = optimize(ev, pad(skels, nominal, torch.float32), [2, 3], phases=2, params=two_rounds)
    ev_ref = PlanEvaluator(model, m, x0, settle_s=1.0)
    best, _, J_ref = optimize_reference(ev_ref, skels, nominal, phases=2, params=two_rounds)
    assert abs(res.best_J - J_ref) <= 1e-3 * max(1.0, J_ref)
    assert res.best == best
    assert res.phases[1].evaluations == 2  # every round moved a skeleton: the cap ended it
    assert res.J[res.best] < res.phases[0].best_J - 1e-3  # phase 2 improved on phase 1
    assert ev.n_rescored > 0
    # the same candidates, one at a time (plus the incumbents the batched rounds re-score)
    assert ev_ref.n_rollouts == ev.n_rollouts - ev.n_rescored


def test_a_validated_step_range_bounds_every_phase_and_the_replan(monkeypatch) -> None:
    from services.planning import optimizer
    from services.planning.replan import replan

    m = Mission.model_validate({"platform": "asv", "start": [0, 0, 0], "goal": [40, 0]})
    model = physics_only_model("asv")
    x0 = model.vehicle.rest_state(torch.zeros(1, 3))[0]
    batch = pad([[1, 1]], [[3.0, 8.0]], torch.float32)  # forward, forward: the goal is far
    free = optimize(PlanEvaluator(model, m, x0, settle_s=1.0), batch, [2], params=ADAM_2)
    assert float(free.durations[0].sum()) > 30.0  # unbounded, it stretches to reach the goal
    model.max_step_s = 5.0
    ev = PlanEvaluator(model, m, x0, settle_s=1.0)
    res = optimize(ev, batch, [2], params=ADAM_2)
    # ceilings max(5 s, 2 x nominal): step 1 may grow to 6 s, step 2 to 16 s, and both do
    assert res.durations[0].tolist() == pytest.approx([6.0, 16.0], abs=1e-6)
    assert float(res.J[0]) > float(free.J[0])
    d_ref, J_ref = uniform_one(ev, [1, 1], [3.0, 8.0])  # the reference bounds phase 1 alike
    d1, J1 = phase1(ev, batch, torch.tensor([[6.0, 16.0]]))
    assert d1[0].tolist() == pytest.approx(d_ref) and float(J1[0]) == pytest.approx(J_ref)
    # the replan's ceilings come from the warm start; with no growth allowed they bind
    monkeypatch.setattr(optimizer, "DEFAULT", replace(optimizer.DEFAULT, trust_growth=1.0))
    dec = replan(model, m, ["move_forward", "move_forward"], [4.0, 8.0], x0)
    assert dec.durations[0] <= 5.0 + 1e-6 and dec.durations[1] <= 8.0 + 1e-6
    assert sum(dec.durations) > 12.0  # it did move: up to the ceilings


def _forward_and_backward_into_a_box() -> tuple[PlanEvaluator, Batch]:
    """An ASV evaluator and two one-step skeletons: forward to the goal, backward into a box."""
    box = {"center": [-4.0, 0.0], "half": [3.0, 1.5]}
    m = Mission.model_validate(
        {"platform": "asv", "start": [0, 0, 0], "goal": [5, 0], "boxes": [box]}
    )
    model = physics_only_model("asv")
    ev = PlanEvaluator(model, m, model.vehicle.rest_state(torch.zeros(1, 3))[0], settle_s=1.0)
    return ev, pad([[1], [2]], [[4.0], [8.0]], torch.float32)


def test_a_skeleton_far_behind_after_phase_1_is_pruned() -> None:
    ev, batch = _forward_and_backward_into_a_box()
    res = optimize(ev, batch, [1, 1], phases=3, params=ADAM_2)
    assert [p.skeletons for p in res.phases] == [2, 1, 1]
    assert res.best == 0 and res.J[1] > 3 * res.J[0] + 5
    scale = float(res.durations[1, 0]) / 8.0  # the pruned one kept its phase-1 result
    assert min(abs(scale - s) for s in ADAM_2.scales) < 1e-5


def test_phase_3_refines_only_the_skeletons_near_the_best(monkeypatch) -> None:

    keep_both = replace(ADAM_2, prune_ratio=1e9)  # both skeletons reach phase 3
    ev, batch = _forward_and_backward_into_a_box()
    two = optimize(ev, batch, [1, 1], phases=2, params=keep_both)
    three = optimize(ev, batch, [1, 1], phases=3, params=keep_both)
    assert [p.skeletons for p in three.phases] == [2, 2, 1]
    assert float(two.J[1]) > keep_both.refine_ratio * float(two.J[0])
    assert torch.equal(three.durations[1], two.durations[1])  # kept its phase-2 result
    assert three.best == 0 and float(three.J[0]) <= float(two.J[0])


class _Bowl:
    """A stand-in evaluator with ``J = sum((d - 3)^2)`` over real steps: phase 3 without a model."""

    def evaluate(self, batch: Batch, base: torch.Tensor | None = None) -> SimpleNamespace:
        return SimpleNamespace(J=((batch.durations - 3.0) ** 2).sum(-1))


@pytest.mark.parametrize(
    ("start", "passes"),
    [
        (3.0, 1 + 3),  # at the minimum: the start point, then 3 iterates that improve nothing
        (6.0, 15 + 1),  # far from it every iterate improves: all 15 and the final scoring
    ],
)
def test_phase_3_stops_after_patience_iterates_without_a_gain(start: float, passes: int) -> None:
    dur = torch.full((1, 2), start)
    J0 = _Bowl().evaluate(Batch(torch.zeros(1, 2, dtype=torch.long), dur)).J
    idx = torch.zeros(1, 2, dtype=torch.long)
    _, J, n = phase3(_Bowl(), idx, dur, J0, [2], params=replace(DEFAULT, adam_patience=3))
    assert n == passes
    assert float(J[0]) <= float(J0[0])
    if start == 6.0:  # Adam at lr 0.2 walked 15 x 0.2 s towards 3
        assert float(J[0]) < 0.1 * float(J0[0])
    _, _, n_all = phase3(_Bowl(), idx, dur, J0, [2], params=replace(DEFAULT, adam_patience=15))
    assert n_all == 16


def test_trial_disturbances_apply_one_at_a_time() -> None:
    from services.planning.evaluate import trial_conditions
    from services.scenarios import load_mission

    m = load_mission("asv", "avoid_tower")
    nominal_current = m.environment.dynamics().current_ned
    conds = []
    for subset in (("start", "current"), ("start",), ("current",), ()):
        pose, env, sensor_g = trial_conditions(m, 3, subset)
        conds.append((pose, env, sensor_g))
    both, start_only, current_only, neither = conds
    assert neither[0].tolist() == m.start and tuple(neither[1].current_ned) == nominal_current
    assert start_only[0].tolist() == both[0].tolist() != m.start
    assert tuple(start_only[1].current_ned) == nominal_current
    assert current_only[0].tolist() == m.start
    assert current_only[1].current_ned == both[1].current_ned != nominal_current
    # the same draws whatever applies: the sensor noise that follows is the trial's own
    follow = {float(torch.randn((), generator=c[2])) for c in (both, start_only, neither)}
    assert len(follow) == 1
    with pytest.raises(ValueError, match="unknown disturbance"):
        trial_conditions(m, 3, ("wind",))


def test_nominal_execution_lands_where_the_plan_predicted() -> None:
    from services.planning import evaluate

    m = Mission.model_validate({"platform": "auv", "start": [0, 0, 5, 0, 0, 0], "goal": [6, 1, 5]})
    model = physics_only_model("auv")
    steps = [
        ("move_forward", 3.37),
        ("sway_right", 0.05),
        ("turn_right", 0.43),
        ("sway_right", 0.12),
        ("move_forward", 2.21),
    ]
    sk = Skeleton(steps=[Step(macro=a, duration=d) for a, d in steps], source="test")
    ms = macro_set("auv")
    ev = PlanEvaluator(model.double(), m, start_state(model, m).double())
    with torch.no_grad():
        pred = ev.evaluate(pad([[ms.index(a) for a, _ in steps]], [sk.durations], ev.dtype))
    trial = evaluate.execute(m, sk, seed=0, disturbances=())  # nominal start and current
    # the same tick commands, integrated at 0.01 s instead of one RK4 step per 0.1 s tick
    assert abs(trial.d_goal_m - float(pred.d_goal[0])) < 0.01


def test_a_zero_length_correction_due_now_stays_for_the_replan() -> None:
    from services.planning.evaluate import pending_from, remaining

    durs = [2.0, 0.0, 0.0, 3.0]  # forward, a zero-length correction pair, forward
    ends = [2.0, 2.0, 2.0, 5.0]
    assert pending_from(durs, ends, 1.9, 0.1) == 0
    assert pending_from(durs, ends, 2.0, 0.1) == 1  # the pair is offered to the replan now
    assert pending_from([0.0, 0.0, 3.0], [0.0, 0.0, 3.0], 0.1, 0.1) == 2  # offered last tick
    assert pending_from([0.4, 0.0, 3.0], [0.4, 0.4, 3.4], 0.4, 0.1) == 1
    assert pending_from(durs, ends, 5.0, 0.1) == 4
    # the forward step ended mid-tick at 1.95 s: the pair has nothing left, and the tick's last
    # 0.05 s went to the next forward step
    ends = [1.95, 1.95, 1.95, 4.95]
    assert pending_from(durs, ends, 2.0, 0.1) == 1
    assert remaining(ends, 1, 2.0) == pytest.approx([0.0, 0.0, 2.95])
    assert remaining(ends, 0, 1.0) == pytest.approx([0.95, 0.0, 0.0, 3.0])


def test_skeletons_end_with_a_zero_length_final_fix() -> None:
    fix = {
        "auv": ["descend", "ascend", "sway_left", "sway_right"],
        "asv": ["turn_left", "turn_right", "move_forward"],
    }
    for platform, macros in fix.items():
        for m in all_missions(platform):
            for sk in geometric_candidates(m):
                assert sk.macros[-len(macros) :] == macros, m.name
                assert sk.durations[-len(macros) :] == [0.0] * len(macros)


def test_the_asv_route_ends_with_a_short_corrected_approach() -> None:
    import math

    from models.dynamics.macros import nominal_duration
    from services.planning.geometric import APPROACH_M

    for m in all_missions("asv"):
        for sk in geometric_candidates(m):
            body = sk.steps[:-3]  # without the zero-length final fix
            assert [s.macro for s in body[-3:-1]] == ["turn_left", "turn_right"], m.name
            assert [s.duration for s in body[-3:-1]] == [0.0, 0.0]
            assert body[-1].macro == "move_forward"
    m = next(m for m in all_missions("asv") if m.name == "straight_line")  # one leg
    dist = math.dist(m.start[:2], m.goal[:2])
    fwd = [s.duration for s in geometric_candidates(m)[0].steps if s.macro == "move_forward"]
    total = nominal_duration("asv", "move_forward", dist)
    assert sum(fwd) == pytest.approx(total)  # the split keeps the leg's nominal time
    assert fwd[-2] == pytest.approx(total * APPROACH_M["asv"] / dist)  # [-1]: the final fix


def test_central_gradient_matches_autograd() -> None:
    m = Mission.model_validate(
        {
            "platform": "asv",
            "start": [0, 0, 0],
            "goal": [5, 2.5],
            "boxes": [{"center": [2.5, 0.4], "half": [0.6, 0.6]}],
        }
    )
    model = physics_only_model("asv")
    ev = PlanEvaluator(model, m, model.vehicle.rest_state(torch.zeros(1, 3))[0], settle_s=1.0)
    idx = torch.tensor([[1, 4, 1], [3, 1, 0]])  # fwd, turn_right, fwd | turn_left, fwd, (pad)
    # no boundary on a 0.1 s tick, and no thrust-saturation kink within +-FD_EPS: with the ASV
    # heading hold the braking after the turn hits the T200 limit, and a first step of 2.03 s
    # put the onset of that clamp inside the difference (1.05 % off autograd; 2.07 s: 0.04 %)
    d = torch.tensor([[2.07, 0.55, 2.46], [0.81, 4.12, 0.0]])
    mask = _mask(Batch(idx, d), [3, 2]).to(d.dtype)
    J, g = central_gradient(ev, idx, d, mask)
    p = d.clone().requires_grad_(True)
    J_ad = ev.evaluate(Batch(idx, p * mask)).J
    J_ad.sum().backward()
    assert torch.allclose(J, J_ad.detach(), atol=1e-5)
    assert (g - p.grad * mask).norm() <= 0.01 * g.norm(), (g, p.grad)
    assert g[1, 2] == 0  # padded step


def test_replan_never_worse_than_the_warm_start_and_guard_keeps_warm() -> None:
    from services.planning.replan import replan

    m = Mission.model_validate({"platform": "asv", "start": [0, 0, 0], "goal": [6, 0]})
    model = physics_only_model("asv")
    measured = model.vehicle.rest_state(torch.tensor([[2.0, 0.3, 0.0]]))[0]  # drifted ahead
    warm = [6.0]
    with torch.no_grad():
        ev = PlanEvaluator(model, m, measured)
        J_warm = float(ev.evaluate(Batch(torch.tensor([[1]]), torch.tensor([warm]))).J[0])
    dec = replan(model, m, ["move_forward"], warm, measured)
    assert J_warm + 1e-6 >= dec.J
    assert dec.accepted == (dec.new_total_s >= 0.5 * dec.warm_total_s)
    far = model.vehicle.rest_state(torch.tensor([[5.9, 0.0, 0.0]]))[0]  # almost there: collapse
    dec = replan(model, m, ["move_forward"], [6.0], far)
    assert not dec.accepted and dec.durations == [6.0] and "collapsed" in dec.reason
    assert dec.collapsed
    off = replan(model, m, ["move_forward"], [6.0], far, use_guard=False)
    assert off.accepted and off.collapsed and off.durations == off.proposed  # executed anyway


def test_only_the_full_replan_search_can_collapse_a_long_plan_and_the_guard_stops_it() -> None:
    from services.planning.replan import replan

    m = Mission.model_validate({"platform": "asv", "start": [0, 0, 0], "goal": [9, 0]})
    model = physics_only_model("asv")
    warm = [12.0]  # a long remaining leg, as planned from the start
    near = model.vehicle.rest_state(torch.tensor([[7.5, 0.0, 0.0]]))[0]  # drifted close
    local = replan(model, m, ["move_forward"], warm, near, use_guard=False)
    # two rounds of 2 s moves or 0.8x rescales: from more than 8 s no collapse is reachable
    assert 0.5 * 12.0 <= local.new_total_s < 12.0 and not local.collapsed
    full = replan(model, m, ["move_forward"], warm, near, search="full")
    assert full.new_total_s < 0.5 * 12.0  # the free search collapses it ...
    ev = PlanEvaluator(model, m, near)
    with torch.no_grad():  # ... because the model predicts that is better
        J_full = ev.evaluate(Batch(torch.tensor([[1]]), torch.tensor([full.proposed]))).J
    assert float(J_full[0]) <= local.J + 1e-6
    assert not full.accepted and full.durations == warm and "collapsed" in full.reason  # guard
    assert full.collapsed
    with pytest.raises(ValueError, match="unknown replan search 'fast'"):
        replan(model, m, ["move_forward"], warm, near, search="fast")


def test_the_replan_turns_and_runs_to_a_goal_beside_the_boat(monkeypatch) -> None:
    """A boat that ended its last leg 2 m beside the goal needs a turn and a forward run
    together: each alone scores worse than staying, so only the joint approach moves find it."""
    import services.planning.replan as rp

    m = Mission.model_validate({"platform": "asv", "start": [0, 0, 0], "goal": [6, 0]})
    model = physics_only_model("asv")
    beside = model.vehicle.rest_state(torch.tensor([[6.0, -2.0, 0.0]]))[0]  # heading north
    macros, warm = ["turn_left", "turn_right", "move_forward"], [0.0, 0.0, 0.05]
    moves = rp.approach_moves(torch.tensor(warm), macros, torch.full((3,), torch.inf))
    assert moves.shape[0] == len(torch.unique(moves, dim=0)) > 0
    assert (moves[:, :2] >= 0).all() and ((moves[:, 0] > 0) | (moves[:, 1] > 0)).all()
    dec = rp.replan(model, m, macros, warm, beside)
    assert dec.accepted and dec.predicted_d_goal_m < 0.7, dec
    assert dec.durations[1] > 2.0 and dec.durations[2] > 1.0  # turned right (east), then ran
    monkeypatch.setattr(rp, "approach_moves", lambda d, ms, c, p: d.new_zeros((0, d.shape[-1])))
    alone = rp.replan(model, m, macros, warm, beside)
    assert alone.predicted_d_goal_m > 1.5  # the one-step moves stay put
