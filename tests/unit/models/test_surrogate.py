"""Hybrid surrogate: invariants, batching, gradients against finite differences, checkpoints."""

import copy
import dataclasses

import pytest
import torch
from torch import Tensor

from models.dynamics import (
    PLATFORMS,
    calm,
    macro_set,
    make_vehicle,
    rk4_step,
    simulate,
    simulate_truth,
)
from models.dynamics.environment import PHYSICS_FORCING_DIM, Environment
from models.surrogate import (
    DRIFT_FORCING_FEATURES,
    HULL_FORCING_IDX,
    WAVE_DRIFT_FEATURES,
    HybridSurrogate,
    SurrogateConfig,
    drift_forcing_features,
    wave_drift_features,
    with_wave_drift,
)
from models.surrogate.checkpoint import CheckpointError, load, save

F64 = torch.float64
N_POSE = {"auv": 6, "asv": 3}


def _model(platform: str, seed: int = 0, scale: float = 0.3) -> HybridSurrogate:
    """A surrogate with a random (non-zero) head so the residual path is exercised."""
    torch.manual_seed(seed)
    m = HybridSurrogate(make_vehicle(platform), SurrogateConfig(platform))
    torch.nn.init.normal_(m.net.head.weight, std=scale)
    m.res_std.fill_(1e-3)
    return m.eval()


@pytest.mark.parametrize("platform", PLATFORMS)
def test_untrained_surrogate_is_the_physics_model(platform: str) -> None:
    cfg = SurrogateConfig(platform, richardson=False)
    m = HybridSurrogate(make_vehicle(platform), cfg).double().eval()
    veh = make_vehicle(platform).double()
    ms = macro_set(platform)
    acts = ms.commands(F64)[ms.index("move_forward")].expand(2, 30, -1)
    x0 = veh.rest_state(torch.zeros(2, N_POSE[platform], dtype=F64))
    with torch.no_grad():
        a = m.rollout(x0, acts, calm(F64))
    b = simulate(veh, x0, acts, calm(F64), dt=m.dt)
    assert torch.allclose(a, b, atol=1e-12)


@pytest.mark.parametrize("platform", PLATFORMS)
def test_the_richardson_correction_extrapolates_two_half_steps(platform: str) -> None:
    """Untrained, the surrogate steps to (16 fine - coarse) / 15 (fine: two RK4 half steps),
    and over a manoeuvre it lands far closer to the truth simulator than the coarse step."""
    m = HybridSurrogate(make_vehicle(platform), SurrogateConfig(platform)).double().eval()
    veh = m.vehicle
    ms = macro_set(platform)
    g = torch.Generator().manual_seed(11)
    n = N_POSE[platform]
    x = veh.rest_state(torch.zeros(4, n, dtype=F64))
    x[:, n:] += torch.randn(4, veh.state_dim - n, generator=g, dtype=F64) * 0.2
    x[:, veh.soc_idx] = 0.9
    a = torch.rand(4, veh.action_dim, generator=g, dtype=F64) * 2 - 1
    coarse = rk4_step(veh, x, a, calm(F64), m.dt)
    fine = rk4_step(veh, rk4_step(veh, x, a, calm(F64), m.dt / 2), a, calm(F64), m.dt / 2)
    with torch.no_grad():
        got = m.step(x, a, calm(F64))
    assert torch.allclose(got, m.project((16 * fine - coarse) / 15, x), atol=1e-12)
    acts = torch.cat(
        [
            ms.commands(F64)[ms.index(k)].expand(1, 40, -1)
            for k in ("move_forward", "turn_left", "move_forward")
        ],
        1,
    )
    x0 = veh.rest_state(torch.zeros(1, N_POSE[platform], dtype=F64))
    truth = simulate_truth(veh, x0, acts, calm(F64), dt=m.dt)[0, -1, :2]
    with torch.no_grad():
        hybrid = m.rollout(x0, acts, calm(F64))[0, -1, :2]
    physics = simulate(veh, x0, acts, calm(F64), dt=m.dt)[0, -1, :2]
    # ASV: 6.7x closer with the heading hold (2.1e-6 vs 1.4e-5 m), 22x before it (why the hold
    # costs the extrapolation was not traced); the AUV 0.1x or better
    assert (hybrid - truth).norm() < 0.2 * (physics - truth).norm()


@pytest.mark.parametrize("platform", PLATFORMS)
def test_invariants_hold_whatever_the_network_says(platform: str) -> None:
    m = _model(platform, scale=50.0).double()  # absurd weights: the output saturates the clip
    veh = m.vehicle
    g = torch.Generator().manual_seed(3)
    acts = torch.rand(8, 40, veh.action_dim, generator=g, dtype=F64) * 2 - 1
    x0 = veh.rest_state(torch.zeros(8, N_POSE[platform], dtype=F64), soc=0.7)
    with torch.no_grad():
        traj = m.rollout(x0, acts, calm(F64))
    ang = traj[..., list(veh.angle_idx)]
    assert ang.min() >= -torch.pi and ang.max() < torch.pi
    lo, hi = veh.thrust_limits()
    thr = traj[..., veh.thrust_idx]
    assert thr.min() >= lo and thr.max() <= hi
    soc = traj[..., veh.soc_idx]
    assert (soc.diff(dim=1) <= 0).all() and soc.min() >= 0


@pytest.mark.parametrize("platform", PLATFORMS)
def test_rollout_gradient_matches_finite_differences(platform: str) -> None:
    m = _model(platform).double()
    veh = m.vehicle
    g = torch.Generator().manual_seed(5)
    x0 = veh.rest_state(torch.zeros(2, N_POSE[platform], dtype=F64))
    x0[:, veh.thrust_idx] = 2.0
    forcing = torch.tensor([0.1, 0.2, 0.0, 3.0, -1.0], dtype=F64)
    acts = (torch.rand(2, 6, veh.action_dim, generator=g, dtype=F64) * 1.2 - 0.6).requires_grad_()

    def final_position(a: torch.Tensor) -> torch.Tensor:
        return veh.position(m.rollout(x0, a, forcing)[:, -1])

    # fast mode: one random projection of the Jacobian instead of one rollout pair per input
    assert torch.autograd.gradcheck(
        final_position, (acts,), eps=1e-6, atol=1e-6, rtol=1e-4, fast_mode=True
    )


@pytest.mark.parametrize("platform", PLATFORMS)
def test_batched_rollout_equals_single(platform: str) -> None:
    m = _model(platform).double()
    veh = m.vehicle
    g = torch.Generator().manual_seed(6)
    acts = torch.rand(4, 20, veh.action_dim, generator=g, dtype=F64) * 2 - 1
    x0 = veh.rest_state(torch.randn(4, N_POSE[platform], generator=g, dtype=F64))
    with torch.no_grad():
        batched = m.rollout(x0, acts, calm(F64))
        for i in range(4):
            single = m.rollout(x0[i : i + 1], acts[i : i + 1], calm(F64))
            assert torch.allclose(batched[i], single[0], atol=1e-12)


def test_checkpoint_roundtrip_and_errors(tmp_path) -> None:
    m = _model("asv")
    path = tmp_path / "asv.pt"
    save(m, path, {"platform": "asv"})
    loaded = load("asv", path=path)
    x = loaded.vehicle.rest_state(torch.zeros(3, 3))
    a = torch.full((3, 2), 0.3)
    assert torch.equal(loaded.step(x, a, calm()), m.step(x, a, calm()))
    assert (tmp_path / "asv.json").exists()
    assert loaded.max_step_s is None  # the card names no validated step range
    val = {"rmse": {}, "physics_only_rmse": {}, "step_s": [2.0, 7.5]}  # as validate_hifi writes
    save(m, path, {"platform": "asv", "validation": val})
    assert load("asv", path=path).max_step_s == 7.5

    with pytest.raises(CheckpointError, match=r"missing\.pt is missing; run `wmplan train"):
        load("asv", path=tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match=r"bad\.pt is unreadable"):
        load("asv", path=bad)
    with pytest.raises(CheckpointError, match=r"is for 'asv'.*expected 'auv'"):
        load("auv", path=path)
    payload = torch.load(path, weights_only=True)
    payload["state_dict"]["net.head.weight"] = torch.zeros(3, 3)
    torch.save(payload, tmp_path / "shape.pt")
    with pytest.raises(CheckpointError, match="does not match the network"):
        load("asv", path=tmp_path / "shape.pt")


def test_the_transient_gate_closes_at_converged_thrust_unless_turned_off(tmp_path) -> None:
    gated = _model("asv")
    veh = gated.vehicle
    a = torch.full((2, 2), 0.4)
    x = veh.rest_state(torch.zeros(2, 3))
    x[:, veh.thrust_idx] = veh.thrust_target(x, a)  # thrusts converged on the command
    f = calm()
    assert gated.residual(x, a, f).abs().max() == 0
    x[:, veh.thrust_idx] -= 2.0  # mid-transient: the gate opens
    assert gated.residual(x, a, f).abs().max() > 0
    x[:, veh.thrust_idx] += 2.0
    free = copy.deepcopy(gated)
    free.config = SurrogateConfig("asv", gated=False)
    assert free.residual(x, a, f).abs().max() > 0  # steady-state dynamics a hi-fi model needs
    save(free, tmp_path / "free.pt", {})
    assert load("asv", path=tmp_path / "free.pt").config.gated is False
    save(gated, tmp_path / "gated.pt", {})
    assert load("asv", path=tmp_path / "gated.pt").config.gated is True


def test_stage_inputs_are_the_rk4_stage_differences_and_configs_must_be_whole(tmp_path) -> None:
    m = _model("asv").double()
    veh = m.vehicle
    g = torch.Generator().manual_seed(8)
    x = veh.rest_state(torch.randn(4, 3, generator=g, dtype=F64))
    x[:, veh.thrust_idx] = torch.tensor([5.0, -3.0], dtype=F64)
    a = torch.rand(4, 2, generator=g, dtype=F64) * 2 - 1
    f = torch.tensor([0.1, 0.2, 0.0, 3.0, -1.0], dtype=F64)
    S, dt = veh.state_dim, m.dt
    k1 = veh.deriv(x, a, f.expand(4, -1))
    k2 = veh.deriv(x + 0.5 * dt * k1, a, f.expand(4, -1))
    k3 = veh.deriv(x + 0.5 * dt * k2, a, f.expand(4, -1))
    k4 = veh.deriv(x + dt * k3, a, f.expand(4, -1))
    z = m.features(x, a, f)  # normalization is the identity until training sets it
    assert z.shape == (4, m.in_dim)
    want = torch.cat((dt * (k2 - k1), dt * (k3 - k2), dt * (k4 - k3)), -1)
    assert torch.allclose(z[:, -3 * S :], want, atol=1e-12) and want.abs().max() > 1e-3

    plain = HybridSurrogate(make_vehicle("asv"), SurrogateConfig("asv", stage_inputs=False))
    assert plain.in_dim == m.in_dim - 3 * S
    save(plain, tmp_path / "plain.pt", {})
    back = load("asv", path=tmp_path / "plain.pt")
    assert back.config.stage_inputs is False and back.in_dim == plain.in_dim
    payload = torch.load(tmp_path / "plain.pt", weights_only=True)
    del payload["config"]["stage_inputs"]  # a config this code cannot read whole is refused
    torch.save(payload, tmp_path / "old.pt")
    with pytest.raises(CheckpointError, match="config keys"):
        load("asv", path=tmp_path / "old.pt")
    save(m.float(), tmp_path / "staged.pt", {})
    assert load("asv", path=tmp_path / "staged.pt").config.stage_inputs is True


def _card(residual_60: float, physics_60: float) -> dict:
    """A model card whose position RMSE grows linearly to the given 60 s values."""

    def table(at_60: float) -> dict:
        return {h: {"position_m": at_60 * int(h) / 60} for h in ("10", "30", "60")}

    return {"validation": {"rmse": table(residual_60), "physics_only_rmse": table(physics_60)}}


def test_the_loader_plans_with_the_residual_only_where_it_wins_by_a_centimetre(tmp_path) -> None:
    from models.surrogate.checkpoint import PLAN_MIN_GAIN_M

    m = _model("asv")
    path = tmp_path / "asv.pt"
    save(m, path, _card(residual_60=0.30, physics_60=0.30 + 5 * PLAN_MIN_GAIN_M))
    assert load("asv", path=path).residual_enabled is True
    save(m, path, _card(residual_60=0.0031, physics_60=0.0045))  # wins by 1.4 mm
    with pytest.warns(UserWarning, match=r"beats the physics-only step by 1\.4 mm"):
        assert load("asv", path=path).residual_enabled is False
    save(m, path, _card(residual_60=0.0090, physics_60=0.0067))  # loses
    with pytest.warns(UserWarning, match="does not beat the physics-only step"):
        assert load("asv", path=path).residual_enabled is False


def test_deepcopy_double_keeps_weights() -> None:
    m = _model("auv")
    d = copy.deepcopy(m).double()
    assert torch.allclose(d.net.head.weight.float(), m.net.head.weight)


def _shared_prefix_batch(veh, T: int, g: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Two roots and children that copy a root's commands up to a tick, then differ (as a
    planner's perturbations do); the last child never differs. Returns actions, base."""
    roots = torch.rand(2, T, veh.action_dim, generator=g, dtype=F64) * 2 - 1
    kids, base = [], []
    for r, tick in ((0, 0), (1, 3), (0, 7), (1, 7), (0, T - 1), (1, T)):
        a = roots[r].clone()
        a[tick:] = torch.rand(T - tick, veh.action_dim, generator=g, dtype=F64) * 2 - 1
        kids.append(a)
        base.append(r)
    acts = torch.cat((roots, torch.stack(kids)))
    return acts, torch.tensor([0, 1, *base])


@pytest.mark.parametrize("platform", PLATFORMS)
def test_shared_prefix_rollout_equals_rollout(platform: str) -> None:
    m = _model(platform).double()
    veh = m.vehicle
    g = torch.Generator().manual_seed(8)
    acts, base = _shared_prefix_batch(veh, 12, g)
    perm = torch.randperm(len(base), generator=g)  # roots need not come first
    acts, base = acts[perm], torch.argsort(perm)[base[perm]]
    x0 = veh.rest_state(torch.zeros(len(base), N_POSE[platform], dtype=F64))
    forcing = torch.tensor([0.1, 0.2, 0.0, 3.0, -1.0], dtype=F64)
    with torch.no_grad():
        full = m.rollout(x0, acts, forcing)
        shared = m.rollout_shared(x0, acts, forcing, base)
        per_row = m.rollout_shared(x0, acts, forcing.expand(len(base), -1), base)
    assert shared.shape == full.shape
    assert torch.allclose(shared, full, atol=1e-12)
    assert torch.allclose(per_row, full, atol=1e-12)
    chain = (torch.arange(len(base)) - 1).clamp(min=0)  # row i's parent is row i - 1, a child
    with pytest.raises(ValueError, match="must be a root"):
        m.rollout_shared(x0, acts, forcing, chain)


@pytest.mark.parametrize(("platform", "gated"), [("asv", True), ("auv", False)])
def test_scan_rollout_equals_rollout(platform: str, gated: bool) -> None:
    """The compiled path's component-wise scan (run eagerly here) is the same model as the
    step-by-step rollout, residual included; ``keep`` returns just those components."""
    m = _model(platform).double()
    m.config = SurrogateConfig(platform, gated=gated)
    veh = m.vehicle
    g = torch.Generator().manual_seed(12)
    acts = torch.rand(3, 25, veh.action_dim, generator=g, dtype=F64) * 2.4 - 1.2
    x0 = veh.rest_state(torch.randn(3, N_POSE[platform], generator=g, dtype=F64))
    forcing = torch.tensor([0.1, 0.2, 0.0, 3.0, -1.0], dtype=F64)
    with torch.no_grad():
        ref = m.rollout(x0, acts, forcing)
        last, traj = m.scan_rollout(x0, acts, forcing, compiled=False)
        _, pos = m.scan_rollout(x0[:1], acts[:1], forcing, compiled=False, keep=veh.pos_idx)
    assert ref[:, 1:].abs().max() > 0 and (ref[:, -1] - ref[:, 0]).abs().max() > 1e-3
    assert torch.allclose(traj, ref, atol=1e-9)
    assert torch.equal(last, traj[:, -1])
    assert torch.allclose(pos[0], ref[0][:, list(veh.pos_idx)], atol=1e-9)
    with torch.no_grad():  # component-major layout: the same numbers, (K, T + 1, B)
        _, comp = m.scan_rollout(x0, acts, forcing, compiled=False, components=True)
    assert torch.equal(comp, traj.permute(2, 1, 0))


@pytest.mark.parametrize("platform", PLATFORMS)
def test_segmented_shared_rollout_equals_rollout(platform: str, monkeypatch) -> None:
    """The compiled ``rollout_shared`` path: candidates join the batch at segment starts at
    least JOIN_TICKS apart, some before their own first tick (run eagerly here)."""
    from models.surrogate import rollout

    monkeypatch.setattr(rollout, "JOIN_TICKS", 4)  # joins at ticks 0, 7, 11 of 12
    m = _model(platform).double()
    veh = m.vehicle
    g = torch.Generator().manual_seed(13)
    T = 12
    acts, base = _shared_prefix_batch(veh, T, g)
    x0 = veh.rest_state(torch.zeros(len(base), N_POSE[platform], dtype=F64))
    forcing = torch.tensor([0.1, 0.2, 0.0, 3.0, -1.0], dtype=F64)
    with torch.no_grad():
        full = m.rollout(x0, acts, forcing)
        rows = torch.arange(len(base))
        differs = (acts != acts[base]).any(-1)
        start = torch.where(differs.any(1), differs.to(torch.int8).argmax(1), T)
        start = torch.where(base == rows, 0, start)
        order = torch.argsort(start, stable=True)
        pos = torch.empty_like(order)
        pos[order] = rows
        for keep in (None, veh.pos_idx):
            out = m._scan_shared(
                x0,
                acts,
                forcing,
                order,
                pos,
                start[order],
                pos[base[order]],
                True,
                compiled=False,
                keep=keep,
            )
            ref = full if keep is None else full[..., list(keep)]
            assert torch.allclose(out, ref, atol=1e-9)
            comp = m._scan_shared(
                x0,
                acts,
                forcing,
                order,
                pos,
                start[order],
                pos[base[order]],
                True,
                compiled=False,
                keep=keep,
                components=True,
            )
            assert comp.shape == (ref.shape[2], T + 1, len(base))
            assert torch.equal(comp, out.permute(2, 1, 0))


@pytest.mark.parametrize("residual", [False, True], ids=["physics-only", "gated-hybrid"])
def test_compiled_scan_rollout_matches_eager(residual: bool) -> None:
    """The production path: inductor lowers the scan with its C++ wrapper (one compile, ~30-60 s
    cold physics-only, as the shipped analytical checkpoints plan; about two minutes for the
    residual path of correction, stage inputs, network and gate, which ``wmplan perf``'s hybrid
    rows and a hi-fi plan compile). A change only the compiler rejects shows up here."""
    m = _model("asv")
    m.residual_enabled = residual
    veh = m.vehicle
    g = torch.Generator().manual_seed(14)
    acts = torch.rand(4, 12, veh.action_dim, generator=g) * 2 - 1
    x0 = veh.rest_state(torch.zeros(4, N_POSE["asv"]))
    forcing = torch.tensor([0.1, 0.2, 0.0, 3.0, -1.0])
    with torch.no_grad():
        ref = m.rollout(x0, acts, forcing)
        out = m.rollout(x0, acts, forcing, compiled=True)
    assert torch.allclose(out, ref, atol=1e-4) and (ref[:, -1] - ref[:, 0]).abs().max() > 0.01


def test_the_wave_drift_adds_its_accelerations_to_surge_sway_and_yaw(tmp_path) -> None:
    """``with_wave_drift``: zero at first (the same step); fitted, it adds ``dt W phi`` to u, v
    and r and nothing else, vanishes in a calm sea, and the compiled path's components and a
    saved checkpoint carry it."""
    m = _model("asv").double()
    m.config = SurrogateConfig("asv", gated=False)
    w = with_wave_drift(m)
    assert w.config.wave_drift and w.drift_w.shape == (3, WAVE_DRIFT_FEATURES)
    veh = m.vehicle
    g = torch.Generator().manual_seed(4)
    x = veh.rest_state(torch.randn(4, 3, generator=g, dtype=F64))
    x[:, veh.state_names.index("u")] = torch.tensor([0.0, 0.5, 1.0, 1.5], dtype=F64)
    a = torch.rand(4, 2, generator=g, dtype=F64) * 2 - 1
    env = Environment((0.1, 0.2, 0.0), 6.0, 250.0, wave_hs=0.9, wave_tp=5.0)
    f, calm_sea = env.forcing(F64), dataclasses.replace(env, wave_hs=0.0).forcing(F64)
    assert torch.equal(w.step(x, a, f), m.step(x, a, f))
    with torch.no_grad():
        w.drift_w.normal_(std=0.05, generator=g)
    u, v, r = (veh.state_names.index(n) for n in ("u", "v", "r"))
    phi = wave_drift_features(x[:, veh.yaw_idx], x[:, u], *f[PHYSICS_FORCING_DIM:])
    d = w.step(x, a, f) - m.step(x, a, f)
    assert torch.allclose(d[:, [u, v, r]], m.dt * phi @ w.drift_w.T, atol=1e-12)
    others = [i for i in range(veh.state_dim) if i not in (u, v, r)]
    assert d[:, others].abs().max() == 0 and d.abs().max() > 1e-4
    assert torch.equal(w.step(x, a, calm_sea), m.step(x, a, calm_sea))
    back = _scan_agrees_and_round_trips(w, x, a, f, tmp_path / "drift.pt")
    assert back.config.wave_drift and torch.allclose(back.drift_w.double(), w.drift_w, atol=1e-7)


def _with_a_fitted_wave_drift(
    seed: int,
) -> tuple[HybridSurrogate, HybridSurrogate, torch.Generator]:
    """An ungated ASV model, its copy with a random wave drift, and the generator that drew it
    (``seed``), for the drift terms' tests."""
    m = _model("asv").double()
    m.config = SurrogateConfig("asv", gated=False)
    wave = with_wave_drift(m)
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        wave.drift_w.normal_(std=0.05, generator=g)
    return m, wave, g


def test_the_drift_s_current_and_wind_terms_read_the_hull_frame(tmp_path) -> None:
    """``with_wave_drift(..., forcing=True)`` keeps a fitted wave drift (the same step) and adds
    the current and wind terms at zero; fitted, they add ``dt W phi`` for the features of
    :func:`drift_forcing_features`, which turn with the heading and vanish in still air and water,
    and the compiled path and a saved checkpoint carry them."""
    m, wave, g = _with_a_fitted_wave_drift(5)
    w = with_wave_drift(wave, forcing=True)
    assert w.config.drift_forcing
    assert w.drift_w.shape == (3, WAVE_DRIFT_FEATURES + DRIFT_FORCING_FEATURES)
    assert torch.equal(w.drift_w[:, :WAVE_DRIFT_FEATURES], wave.drift_w)
    veh = m.vehicle
    x = veh.rest_state(torch.randn(4, 3, generator=g, dtype=F64))
    a = torch.rand(4, 2, generator=g, dtype=F64) * 2 - 1
    env = Environment((0.1, -0.05, 0.0), 6.0, 250.0, wave_hs=0.6, wave_tp=5.0)
    f = env.forcing(F64)
    still = Environment((0.0, 0.0, 0.0), 0.0, 0.0, wave_hs=0.6, wave_tp=5.0).forcing(F64)
    assert torch.equal(w.step(x, a, f), wave.step(x, a, f))
    with torch.no_grad():
        w.drift_w[:, WAVE_DRIFT_FEATURES:].normal_(std=0.05, generator=g)
    psi, cw_ned = x[:, veh.yaw_idx], [f[i] for i in HULL_FORCING_IDX]  # current, wind (n, e)
    phi = drift_forcing_features(psi, *cw_ned)
    assert phi.shape == (4, DRIFT_FORCING_FEATURES)
    u, v, r = (veh.state_names.index(n) for n in ("u", "v", "r"))
    d = w.step(x, a, f) - wave.step(x, a, f)
    want = m.dt * phi @ w.drift_w[:, WAVE_DRIFT_FEATURES:].T
    assert torch.allclose(d[:, [u, v, r]], want, atol=1e-12) and d.abs().max() > 1e-4
    assert torch.equal(w.step(x, a, still), wave.step(x, a, still))
    c_f, c_s = phi[:, 0], phi[:, 1]  # the current's speed, whichever way the hull points
    assert torch.allclose(c_f**2 + c_s**2, torch.full((4,), 0.1**2 + 0.05**2, dtype=F64))
    assert (drift_forcing_features(psi + 1.0, *cw_ned) - phi).abs().max() > 0.01
    back = _scan_agrees_and_round_trips(w, x, a, f, tmp_path / "forcing.pt")
    assert back.config.drift_forcing and torch.allclose(back.drift_w.double(), w.drift_w, atol=1e-7)


def _scan_agrees_and_round_trips(
    w: HybridSurrogate, x: Tensor, a: Tensor, f: Tensor, path
) -> HybridSurrogate:
    """Checks that ``w``'s scan (the compiled path's components) rolls out like its tensor step
    for 20 steps of the commands ``a`` ``(4, 2)``, and that it saves and loads to the same step;
    returns the loaded model."""
    acts = a[:, None].expand(4, 20, 2)
    with torch.no_grad():
        ref = w.rollout(x, acts, f)
        _, traj = w.scan_rollout(x, acts, f, compiled=False)
    assert torch.allclose(traj, ref, atol=1e-9)
    save(w.float(), path, {})
    back = load("asv", path=path)
    assert back.in_dim == w.in_dim
    assert torch.allclose(back.double().step(x, a, f), w.double().step(x, a, f), atol=1e-5)
    return back
