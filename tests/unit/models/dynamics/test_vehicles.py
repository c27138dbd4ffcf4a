"""Vehicle models: shapes, batching, invariants, macros and the component checks."""

import pytest
import torch

from models.dynamics import (
    PLATFORMS,
    Environment,
    calm,
    macro_set,
    make_vehicle,
    rk4_step,
    simulate,
    simulate_truth,
)
from models.dynamics.integrate import CONTROL_DT
from models.dynamics.macros import (
    STEADY_MAX_S,
    nominal_duration,
    response_table,
    steady_rates,
)
from models.dynamics.sensors import sensor_for
from models.dynamics.thrusters import BatteryParams, relative_power
from models.validation.checks import CHECKS, run_checks

F64 = torch.float64
N_POSE = {"auv": 6, "asv": 3}


@pytest.mark.parametrize("platform", PLATFORMS)
@pytest.mark.parametrize("check", CHECKS, ids=lambda c: c.__name__.removeprefix("check_"))
def test_component_check_passes(platform: str, check) -> None:
    result = check(platform)
    assert result.passed, result.detail


def test_unknown_platform_is_a_clear_error() -> None:
    with pytest.raises(KeyError, match="unknown platform 'rov'"):
        run_checks("rov")


@pytest.mark.parametrize("platform", PLATFORMS)
def test_batched_rollout_equals_one_at_a_time(platform: str) -> None:
    veh = make_vehicle(platform).double()
    g = torch.Generator().manual_seed(7)
    acts = torch.rand(5, 40, veh.action_dim, generator=g, dtype=F64) * 2 - 1
    x0 = veh.rest_state(torch.randn(5, N_POSE[platform], generator=g, dtype=F64) * 0.1)
    env = Environment(current_ned=(0.2, -0.1, 0.0), wind_speed=6.0, wind_from_deg=250.0)
    batched = simulate(veh, x0, acts, env.forcing(F64))
    for i in range(5):
        single = simulate(veh, x0[i : i + 1], acts[i : i + 1], env.forcing(F64))
        assert torch.allclose(batched[i], single[0], atol=1e-12)


@pytest.mark.parametrize("platform", PLATFORMS)
def test_rk4_converges_to_truth(platform: str) -> None:
    """Halving the step shrinks the error ~16x (fourth order); > 6x rules out second order."""
    veh = make_vehicle(platform).double()
    ms = macro_set(platform)
    acts = ms.commands(F64)[ms.index("move_forward")].expand(1, 50, -1)
    x0 = veh.rest_state(torch.zeros(1, N_POSE[platform], dtype=F64))
    truth = simulate(veh, x0, acts, calm(F64), substeps=40)[0, -1]
    e1 = (simulate(veh, x0, acts, calm(F64), substeps=2)[0, -1] - truth).abs().max()
    e2 = (simulate(veh, x0, acts, calm(F64), substeps=4)[0, -1] - truth).abs().max()
    assert e2 < e1 / 6


@pytest.mark.parametrize("platform", PLATFORMS)
def test_angles_wrap_and_soc_never_rises(platform: str) -> None:
    veh = make_vehicle(platform).double()
    ms = macro_set(platform)
    turn = ms.commands(F64)[ms.index("turn_right")].expand(1, 300, -1)
    traj = simulate(
        veh,
        veh.rest_state(torch.zeros(1, N_POSE[platform], dtype=F64)),
        turn,
        calm(F64),
        substeps=2,
    )
    ang = traj[..., list(veh.angle_idx)]
    assert ang.min() >= -torch.pi and ang.max() < torch.pi
    assert (traj[..., veh.soc_idx].diff(dim=1) <= 0).all()
    # a full turn happened, so the wrap was exercised
    psi = traj[0, :, veh.state_names.index("psi")]
    assert (psi.diff().abs() > 3.0).any()


def test_finish_step_clamps_a_rising_soc() -> None:
    veh = make_vehicle("asv").double()
    x = veh.rest_state(torch.zeros(1, 3, dtype=F64), soc=0.5)
    x_up = x.clone()
    x_up[0, veh.soc_idx] = 0.6
    assert veh.finish_step(x_up, x)[0, veh.soc_idx].item() == 0.5


def test_thruster_power_follows_momentum_theory() -> None:
    """``relative_power`` is ``(|T| / T_ref)^1.5`` (written ``u sqrt(u)`` for the compiled
    step): same values as ``pow`` over both thrust signs, and 1 at the reference thrust."""
    bat = BatteryParams(capacity_j=1.0e6, hotel_w=20.0)
    thrust = torch.linspace(-60.0, 60.0, 241, dtype=F64)
    expected = (thrust.abs() / bat.thruster_ref_thrust_n + 1e-12) ** 1.5
    torch.testing.assert_close(relative_power(thrust, bat), expected, rtol=1e-12, atol=0.0)
    ref = torch.tensor([bat.thruster_ref_thrust_n], dtype=F64)
    assert relative_power(ref, bat).item() == pytest.approx(1.0, abs=1e-9)
    assert relative_power(-ref, bat).item() == pytest.approx(1.0, abs=1e-9)


def test_asv_has_no_sway_macro_and_auv_has_nine() -> None:
    assert macro_set("asv").names == (
        "stabilize",
        "move_forward",
        "move_backward",
        "turn_left",
        "turn_right",
    )
    assert len(macro_set("auv").names) == 9
    assert {"sway_left", "sway_right", "ascend", "descend"} <= set(macro_set("auv").names)
    with pytest.raises(KeyError, match="unknown macro 'sway_left' for asv"):
        macro_set("asv").index("sway_left")


@pytest.mark.parametrize("platform", PLATFORMS)
def test_macros_move_the_way_their_names_say(platform: str) -> None:
    rates = steady_rates(platform)
    u = 0
    assert rates["move_forward"][u] > 0.3 and rates["move_backward"][u] < -0.3
    r = -1
    assert rates["turn_right"][r] > 0.3 and rates["turn_left"][r] < -0.3
    if platform == "auv":
        assert rates["sway_right"][1] > 0.3 and rates["sway_left"][1] < -0.3
        assert rates["descend"][2] > 0.2 and rates["ascend"][2] < -0.2  # NED: +z is down
        assert max(abs(v) for v in rates["stabilize"]) < 1e-6


@pytest.mark.parametrize("platform", PLATFORMS)
def test_the_response_table_ends_steady_and_extrapolates_at_its_rate(platform: str) -> None:
    table = response_table(platform)
    n = len(table["move_forward"])
    assert n - 1 < round(STEADY_MAX_S / CONTROL_DT)  # settled before the cap
    for macro, d in table.items():
        assert len(d) == n
        last, before = d[-1] - d[-11], d[-11] - d[-21]  # the last two seconds' displacement
        assert abs(last - before) < 1e-7, macro  # no acceleration left to tabulate
    d = table["move_forward"]
    speed = (d[-1] - d[-2]) / CONTROL_DT
    assert speed == pytest.approx(steady_rates(platform)["move_forward"][0], rel=1e-6)
    t_end = (n - 1) * CONTROL_DT  # 10 s past the table's end is 10 s at the steady speed
    assert nominal_duration(platform, "move_forward", d[-1] + 10 * speed) == pytest.approx(
        t_end + 10.0, abs=1e-9
    )


def test_asv_wind_pushes_downwind() -> None:
    veh = make_vehicle("asv").double()
    env = Environment(wind_speed=10.0, wind_from_deg=270.0)  # from the west: blows toward east
    x0 = veh.rest_state(torch.zeros(1, 3, dtype=F64))
    traj = simulate(veh, x0, torch.zeros(1, 300, 2, dtype=F64), env.forcing(F64), substeps=2)
    assert traj[0, -1, 1] > 0.05  # east displacement
    assert abs(traj[0, -1, 0].item()) < abs(traj[0, -1, 1].item())


def test_asv_heading_hold_keeps_the_heading_a_turn_leaves() -> None:
    """The autopilot's reference heading (psi + e_psi) turns at the set rate while a turn macro
    runs and stays where the turn left it after; a beam wind weathervanes a move_forward without
    the hold, and under it the heading settles at a steady offset from the reference."""
    from dataclasses import replace

    from models.dynamics.blueboat import Blueboat, BlueboatParams

    ms = macro_set("asv")
    cmd = ms.commands(F64)
    acts = torch.cat(
        (
            cmd[ms.index("turn_left")].expand(1, 20, -1),
            cmd[ms.index("move_forward")].expand(1, 300, -1),
        ),
        1,
    )
    env = Environment(wind_speed=8.0, wind_from_deg=0.0)  # from the north: abeam after the turn
    runs = {}
    for gain in (0.0, BlueboatParams().heading_hold_gain):
        veh = Blueboat(replace(BlueboatParams(), heading_hold_gain=gain)).double()
        x0 = veh.rest_state(torch.tensor([[0.0, 0.0, 0.0]], dtype=F64))
        runs[gain] = simulate(veh, x0, acts, env.forcing(F64), substeps=5)[0]
    free, held = runs.values()
    p = BlueboatParams()
    r_set = -14.0 * p.turn_rate_per_nm  # the turn_left macro's 14 N m demand, to port
    ref = held[:, 2] + held[:, 9]
    assert torch.allclose(ref[:21], r_set * CONTROL_DT * torch.arange(21, dtype=F64), atol=1e-9)
    psi_turn = ref[20]
    assert torch.allclose(ref[20:], psi_turn.expand(301), atol=1e-9)  # whatever the wind does
    drift_free = (free[-1, 2] - psi_turn).abs().item()
    drift_held = (held[-1, 2] - psi_turn).abs().item()
    assert drift_free > 0.5  # rad after 30 s: weathervaning under the rate loop alone
    # the hold leaves a steady offset, the wind moment over K_psi (0.09 rad), not a drift
    assert drift_held < 0.2 * drift_free
    assert (held[-50:, 2] - held[-1, 2]).abs().max() < 1e-3


def test_asv_turns_end_on_the_set_heading_with_the_hifi_thrusters_too() -> None:
    """The hi-fi stand-in's slower, asymmetric thrusters deliver less yaw moment than the demand
    (the open-loop pivot turn ended ~10 % short of the analytical one: 0.07 rad after 2 s, 0.13
    after 4 s): the rate loop's integral, the heading hold, makes it up, so both boats end a
    turn within 0.01 rad of each other once the hold has settled."""
    from models.dynamics.blueboat import BlueboatParams
    from models.sim.hifi import HIFI_FORCING_DIM, make_hifi_vehicle

    ms = macro_set("asv")
    cmd = ms.commands(F64)
    for turn_ticks in (20, 40):
        acts = torch.cat(
            (
                cmd[ms.index("turn_left")].expand(1, turn_ticks, -1),
                cmd[ms.index("move_forward")].expand(1, 60, -1),
            ),
            1,
        )
        heading = []
        for veh, dim in (
            (make_vehicle("asv").double(), None),
            (make_hifi_vehicle("asv").double(), HIFI_FORCING_DIM),
        ):
            forcing = calm(F64) if dim is None else torch.zeros(dim, dtype=F64)
            x0 = veh.rest_state(torch.zeros(1, 3, dtype=F64))
            heading.append(simulate(veh, x0, acts, forcing, substeps=5)[0, -1, 2].item())
        set_heading = -14.0 * BlueboatParams().turn_rate_per_nm * turn_ticks * CONTROL_DT
        assert abs(heading[0] - heading[1]) < 0.01, heading
        assert abs(heading[0] - set_heading) < 0.03, heading


def test_truth_simulator_rejects_incompatible_dt() -> None:
    veh = make_vehicle("asv")
    with pytest.raises(ValueError, match="multiple of TRUTH_DT"):
        simulate_truth(
            veh, veh.rest_state(torch.zeros(1, 3)), torch.zeros(1, 2, 2), calm(), dt=0.015
        )


def test_float32_model_keeps_dtype() -> None:
    veh = make_vehicle("auv")
    x = veh.rest_state(torch.zeros(3, 6))
    y = rk4_step(veh, x, torch.zeros(3, 8), calm(), 0.1)
    assert y.dtype == torch.float32 and y.shape == (3, 21)


@pytest.mark.parametrize("platform", PLATFORMS)
def test_sensor_is_seeded(platform: str) -> None:
    veh = make_vehicle(platform).double()
    x = veh.rest_state(torch.zeros(4, N_POSE[platform], dtype=F64))
    s = sensor_for(platform)
    a = s.measure(x, torch.Generator().manual_seed(11))
    b = s.measure(x, torch.Generator().manual_seed(11))
    assert torch.equal(a, b) and not torch.equal(a, x)


@pytest.mark.parametrize("platform", PLATFORMS)
def test_component_form_is_the_same_model(platform: str) -> None:
    """``deriv_components`` (the compiled rollout's form) equals ``deriv`` term by term, on
    random states with saturating commands and per-row forcing."""
    veh = make_vehicle(platform).double()
    g = torch.Generator().manual_seed(11)
    B = 64
    x = torch.randn(B, veh.state_dim, generator=g, dtype=F64) * 0.5
    x[:, veh.thrust_idx] *= 40.0
    x[:, veh.soc_idx] = 0.8
    a = torch.rand(B, veh.action_dim, generator=g, dtype=F64) * 2.4 - 1.2
    f = torch.randn(B, 5, generator=g, dtype=F64) * 0.5
    ref = veh.deriv(x, a, f)
    comp = torch.stack(veh.deriv_components(x.unbind(-1), a.unbind(-1), f.unbind(-1)), -1)
    assert torch.allclose(comp, ref, rtol=1e-12, atol=1e-12)
    tgt = torch.stack(veh.thrust_target_components(x.unbind(-1), a.unbind(-1)), -1)
    assert torch.allclose(tgt, veh.thrust_target(x, a), atol=1e-12)
    assert veh.components_match_deriv


def test_hifi_vehicles_have_no_component_form() -> None:
    from models.sim.hifi import make_hifi_vehicle

    for platform in PLATFORMS:  # their deriv adds terms: the compiled scan must not use them
        assert not make_hifi_vehicle(platform).components_match_deriv
