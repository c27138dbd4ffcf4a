"""The internal states estimated from a measurement match the truth simulator's, on random
macro plans reported mid-step and at step ends."""

from __future__ import annotations

import math
import random

import pytest
import torch

from models.dynamics.environment import Environment
from models.dynamics.frames import rzyx
from models.dynamics.integrate import CONTROL_DT, TRUTH_DT, rk4_step
from models.dynamics.macros import macro_set, make_vehicle
from services.planning.state_estimate import Measurement, estimate_state, executed_ticks

START = {"asv": [1.0, -2.0, 0.4], "auv": [0.0, 0.0, 3.0, 0.0, 0.0, -0.6]}
# tolerance per estimated state: thrust N, share of the energy used (soc: settled thrust, not
# the transients), heading error rad
TOL = {"asv": (0.5, 0.3, 1e-6), "auv": (0.1, 0.1, None)}


def _fly(platform: str, macros: list[str], durs: list[float], elapsed: float) -> torch.Tensor:
    veh = make_vehicle(platform).double()
    x = veh.rest_state(torch.tensor(START[platform], dtype=torch.float64))
    f = Environment((0.12, -0.05, 0.0), 5.0 if platform == "asv" else 0.0, 200.0).forcing(
        torch.float64
    )
    for a in executed_ticks(platform, macros, durs, elapsed):
        for _ in range(round(CONTROL_DT / TRUTH_DT)):
            x = rk4_step(veh, x, a, f, TRUTH_DT)
    return x


def _measure(platform: str, x: torch.Tensor) -> Measurement:
    if platform == "asv":
        R = rzyx(*torch.tensor([0.0, 0.0, float(x[2])], dtype=torch.float64))
        v = (R @ torch.tensor([float(x[3]), float(x[4]), 0.0], dtype=torch.float64)).tolist()
        return Measurement((float(x[0]), float(x[1])), float(x[2]), tuple(v), float(x[5]))
    v = (rzyx(x[3], x[4], x[5]) @ x[6:9]).tolist()
    return Measurement(
        tuple(x[:3].tolist()),
        float(x[5]),
        tuple(v),
        float(x[11]),
        roll=float(x[3]),
        pitch=float(x[4]),
        roll_rate=float(x[9]),
        pitch_rate=float(x[10]),
        vertical_measured=True,
    )


@pytest.mark.parametrize("platform", ["asv", "auv"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_estimate_matches_the_truth_state(platform: str, seed: int) -> None:
    rnd = random.Random(seed)
    names = macro_set(platform).names[1:]
    macros = [rnd.choice(names) for _ in range(4)]
    durs = [round(rnd.uniform(1.0, 6.0), 1) for _ in macros]
    elapsed = round(rnd.uniform(0.5, sum(durs)), 1)  # anywhere, mid-step included
    x = _fly(platform, macros, durs, elapsed)
    ticks = executed_ticks(platform, macros, durs, elapsed)
    heading0 = START[platform][-1]
    est, src = estimate_state(platform, heading0, ticks, _measure(platform, x))
    veh = make_vehicle(platform)
    t_tol, soc_tol, e_tol = TOL[platform]
    for k, name in enumerate(veh.state_names):
        truth = float(x[k])
        if src[name] == "measured":
            assert est[k] == pytest.approx(truth, abs=1e-9), name
        elif name == "soc":
            assert est[k] == pytest.approx(truth, abs=soc_tol * (1.0 - truth))
        elif name == "e_psi":
            assert math.remainder(est[k] - truth, 2 * math.pi) == pytest.approx(0, abs=e_tol)
        else:
            assert name in veh.state_names[veh.thrust_idx]
            assert est[k] == pytest.approx(truth, abs=t_tol), name
    internal = {n for n, s in src.items() if s == "estimated"}
    expected = set(veh.state_names[veh.thrust_idx]) | {"soc"}
    assert internal == (expected | {"e_psi"} if platform == "asv" else expected)


def test_reported_thrust_and_battery_are_used_and_flagged() -> None:
    m = Measurement((0.0, 0.0), 0.1, (0.5, 0.0, 0.0), 0.0, thrust_fraction=(0.5, 0.5), soc=0.8)
    est, src = estimate_state("asv", 0.0, executed_ticks("asv", ["move_forward"], [5.0], 2.0), m)
    veh = make_vehicle("asv")
    assert est[veh.soc_idx] == 0.8 and src["soc"] == "measured"
    assert est[6] == pytest.approx(0.5 * veh.params.t_max) and src["n_p"] == "measured"
    assert src["e_psi"] == "estimated"
    assert est[3] == pytest.approx(0.5 * math.cos(0.1)) and est[4] == pytest.approx(
        -0.5 * math.sin(0.1)
    )
