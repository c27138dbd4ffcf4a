"""The hi-fi stand-in simulator: same interfaces as the analytical one, the documented gaps,
a seeded time-varying world."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from models.dynamics.environment import FORCING_DIM, PHYSICS_FORCING_DIM, Environment
from models.dynamics.integrate import simulate_truth
from models.dynamics.macros import macro_set, make_vehicle
from models.sim.hifi import (
    ASV_HIFI,
    AUV_HIFI,
    HIFI_FORCING_DIM,
    BlueboatHifi,
    BlueROV2Hifi,
    HifiWorld,
    make_hifi_vehicle,
    simulate_hifi,
)
from services.domain import Skeleton, Step
from services.planning.evaluate import execute, execute_trials
from services.scenarios import load_mission

F64 = torch.float64
ENV = Environment((0.1, 0.05, 0.0), 6.0, 240.0, 0.8, 5.0)


def _neutral(hp, tau_a):
    return dataclasses.replace(
        hp,
        tau_a=tau_a,
        slew_n_per_s=1e9,
        deadband=0.0,
        fwd_gain=1.0,
        rev_gain=1.0,
        convexity=0.0,
        damping_scale=1.0,
        k_surge_from_sway=0.0,
        k_surge_sway_yaw=0.0,
        k_yaw_speed=0.0,
        current_sigma=0.0,
        wave_force_per_slope=0.0,
        wave_drift_per_hs2=0.0,
    )


def _forward(platform: str, seconds: float = 10.0):
    ms = macro_set(platform)
    return ms.commands(F64)[ms.index("move_forward")].expand(1, round(seconds / 0.1), -1)


@pytest.mark.parametrize("platform", ["asv", "auv"])
def test_same_interfaces_and_the_gap_is_in_the_documented_terms(platform):
    hv, av = make_hifi_vehicle(platform).double(), make_vehicle(platform).double()
    assert (hv.state_names, hv.action_dim, hv.pos_idx) == (
        av.state_names,
        av.action_dim,
        av.pos_idx,
    )
    n_pose = 6 if platform == "auv" else 3
    x0 = av.rest_state(torch.zeros(1, n_pose, dtype=F64))
    acts = _forward(platform)  # 1000 steps of 0.01 s per simulator
    truth = simulate_truth(av, x0, acts, ENV.forcing(F64))
    # with every hi-fi term neutral the hi-fi simulator is the analytical one
    cls, hp = (BlueboatHifi, ASV_HIFI) if platform == "asv" else (BlueROV2Hifi, AUV_HIFI)
    neutral = cls(_neutral(hp, av.tau_a)).double()
    same = simulate_hifi(neutral, x0, acts, HifiWorld([ENV], neutral.hp))
    assert (same[0, -1, :3] - truth[0, -1, :3]).abs().max() < 1e-6
    hifi = simulate_hifi(hv, x0, acts, HifiWorld([ENV], hv.hp, torch.Generator().manual_seed(0)))
    gap = (hifi[0, -1, list(av.pos_idx)] - truth[0, -1, list(av.pos_idx)]).norm()
    assert 0.2 < gap < 10.0  # a real, bounded gap over 10 s (ASV 2.4 m, AUV 0.8 m)
    soc = hifi[0, :, hv.soc_idx]
    assert bool((soc[1:] <= soc[:-1] + 1e-12).all())
    # the lag: 0.15 s after a step the hi-fi thrust is further from its target
    thr = slice(hv.thrust_idx.start, hv.thrust_idx.stop)
    k = 2  # 0.2 s
    assert hifi[0, k, thr].abs().sum() < truth[0, k, thr].abs().sum()


def test_world_is_seeded_calm_without_waves_and_the_current_stays_near_its_mean():
    calm = Environment((0.1, 0.0, 0.0), 0.0, 0.0, 0.0, 0.0)
    w1 = HifiWorld([ENV, calm], ASV_HIFI, torch.Generator().manual_seed(3))
    w2 = HifiWorld([ENV, calm], ASV_HIFI, torch.Generator().manual_seed(3))
    cur = []
    for _ in range(600):
        f1, f2 = w1.forcing(), w2.forcing()
        assert torch.equal(f1, f2) and f1.shape == (2, HIFI_FORCING_DIM)
        assert torch.all(f1[1, FORCING_DIM:] == 0)  # Hs = 0: no wave force
        cur.append(f1[1, 0].item())
        w1.step(0.1)
        w2.step(0.1)
    assert abs(sum(cur) / len(cur) - 0.1) < 4 * ASV_HIFI.current_sigma
    assert max(abs(c - 0.1) for c in cur) > 0  # it does vary


def test_the_forcings_sea_state_lies_along_the_hifi_wave_force():
    """The sea state the surrogate may read (Hs along the waves' heading, Tp) describes the
    waves the hi-fi world makes: its wave force acts along that heading, and a calm sea has
    neither."""
    sea = ENV.forcing(F64)[PHYSICS_FORCING_DIM:]
    assert torch.isclose(sea[:2].norm(), torch.tensor(0.8, dtype=F64)) and sea[2] == 5.0
    wn, we = ENV.wind_ned()
    assert torch.allclose(sea[:2] / 0.8, torch.tensor([wn, we], dtype=F64) / 6.0)  # with the wind
    w = HifiWorld([ENV], ASV_HIFI, torch.Generator().manual_seed(0))
    forces = []
    for _ in range(50):
        f = w.forcing()[0]
        assert torch.equal(f[PHYSICS_FORCING_DIM:FORCING_DIM], sea)  # the mean sea state
        forces.append(f[FORCING_DIM : FORCING_DIM + 2])
        w.step(0.1)
    forces = torch.stack(forces)
    cross = forces[:, 0] * sea[1] - forces[:, 1] * sea[0]
    assert forces.norm(dim=-1).max() > 1.0 and cross.abs().max() < 1e-9
    calm_sea = dataclasses.replace(ENV, wave_hs=0.0).forcing(F64)
    assert torch.all(calm_sea[PHYSICS_FORCING_DIM:] == 0)


def test_execute_in_hifi_is_reproducible_and_differs_from_analytical():
    m = load_mission("asv", "straight_line")
    sk = Skeleton(steps=[Step(macro="move_forward", duration=12.0)])
    a = execute(m, sk, seed=1, sim="hifi")
    b = execute(m, sk, seed=1, sim="hifi")
    c = execute(m, sk, seed=1)
    assert a.d_goal_m == b.d_goal_m
    assert abs(a.d_goal_m - c.d_goal_m) > 0.1
    with pytest.raises(ValueError, match="unknown simulator"):
        execute(m, sk, seed=1, sim="gazebo")


def test_trials_run_in_lockstep_give_each_trial_its_own_result():
    """A batch of trials equals each trial run alone, also with replans that make the trials
    end at different times (a finished trial is held while the others run on)."""
    from models.surrogate.checkpoint import load

    m = load_mission("asv", "straight_line")
    m = m.model_copy(update={"goal": [5.0, 0.5]})  # close, so each trial's replans differ
    sk = Skeleton(
        steps=[
            Step(macro="move_forward", duration=3.0),
            Step(macro="turn_left", duration=0.4),
            Step(macro="move_forward", duration=2.0),
        ]
    )
    model = load("asv")
    together = execute_trials(m, sk, [0, 1], model=model, mpc=True, sim="hifi")
    alone = [execute(m, sk, seed=s, model=model, mpc=True, sim="hifi") for s in (0, 1)]
    for a, b in zip(together, alone, strict=True):
        assert a.d_goal_m == pytest.approx(b.d_goal_m, abs=1e-9)
        assert a.path_m == pytest.approx(b.path_m, abs=1e-9)
        assert a.energy_j == pytest.approx(b.energy_j, abs=1e-6)
        assert (a.collisions, a.executed) == (b.collisions, b.executed)
        assert [r["durations"] for r in a.replans] == [r["durations"] for r in b.replans]
    # replanned apart, so the two plans end at different times
    assert together[0].replans[-1]["durations"] != together[1].replans[-1]["durations"]
    assert together[0].d_goal_m != together[1].d_goal_m
    assert execute_trials(m, sk, []) == []
