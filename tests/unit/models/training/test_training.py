"""Training smoke test and data-generation properties."""

import json
from dataclasses import replace

import pytest
import torch

from app.cli import main
from models.dynamics import make_vehicle
from models.dynamics.environment import PHYSICS_FORCING_DIM
from models.dynamics.macros import macro_set
from models.surrogate import (
    DRIFT_FORCING_FEATURES,
    WAVE_DRIFT_FEATURES,
    HybridSurrogate,
    SurrogateConfig,
)
from models.surrogate.checkpoint import checkpoint_path, load, read_card
from models.training.data import (
    TransitionData,
    cut_runs,
    generate,
    generate_macro_runs,
    simulate_macro_runs,
)
from models.training.train import (
    LR_FLOOR,
    TrainConfig,
    fit_normalization,
    lr_factor,
    prepare,
    set_features,
    train,
)


def test_data_is_seeded_and_physical() -> None:
    a = generate(make_vehicle("asv"), 2000, seed=3)
    b = generate(make_vehicle("asv"), 2000, seed=3)
    assert torch.equal(a.states, b.states) and a.n_transitions == 2000
    assert torch.isfinite(a.states).all()
    assert set(a.kind.tolist()) <= {0, 1, 2, 3, 4}
    assert (a.states[..., 8].diff(dim=1) <= 0).all()  # soc


def test_auv_data_stays_upright() -> None:
    d = generate(make_vehicle("auv"), 4000, seed=1)
    assert d.states[..., 3:5].abs().max() < 1.2  # roll/pitch: the autopilot holds attitude


def test_training_reduces_the_residual_error() -> None:
    data = generate(make_vehicle("asv"), 6000, seed=0)
    tr, va = data.split(0.2, torch.Generator().manual_seed(0))
    # without the Richardson correction the target is the whole coarse-step gap, whose
    # structure 4 epochs on 4800 transitions can learn (what the correction leaves they cannot)
    m = HybridSurrogate(make_vehicle("asv"), SurrogateConfig("asv", richardson=False))
    res = train(m, tr, va, TrainConfig(max_epochs=4, rollout_every=4), progress=False)
    assert res.epochs == 4
    first = res.history[0]["one_step"]
    assert res.history[-1]["one_step"] < first
    prep = prepare(m, va)
    # the validation loss training scored on its once-computed inputs (set_features) is the one
    # the restored best network gives on inputs computed now
    r = m.residual(prep.x, prep.a, prep.f)
    val = (((r - prep.target) / m.res_std.double()) ** 2).mean().item()
    assert val == pytest.approx(res.history[res.best_epoch - 1]["val_one_step"], rel=1e-4)
    # the coarse step is close to truth: under 1 mm of position per 0.1 s step
    assert prep.target[:, :2].abs().max() < 1e-3
    # and the correction leaves the network a small part of that gap
    left = prepare(HybridSurrogate(make_vehicle("asv"), SurrogateConfig("asv")), va).target
    assert left.pow(2).sum() < 0.05 * prep.target.pow(2).sum()


def test_the_fitted_inputs_are_the_ones_the_network_then_sees() -> None:
    m = HybridSurrogate(make_vehicle("asv"), SurrogateConfig("asv"))
    prep = prepare(m, generate(make_vehicle("asv"), 600, seed=2))
    fit_normalization(m, prep)  # fills prep.z from its own statistics pass
    fitted = prep.z
    set_features(m, prep)  # model.features afresh, with the fitted buffers
    assert fitted.dtype == prep.z.dtype == torch.float32
    assert fitted.shape == (600, m.in_dim)
    torch.testing.assert_close(fitted, prep.z, rtol=1e-6, atol=1e-6)
    assert fitted.mean(0).abs().max() < 1e-3  # normalized: the fit's own set is centred


def test_the_cosine_schedule_anneals_over_the_budget() -> None:
    steps = [lr_factor("cosine", p / 10) for p in range(11)]
    assert steps[0] == 1.0 and steps[-1] == pytest.approx(LR_FLOOR)
    assert all(a > b for a, b in zip(steps, steps[1:], strict=False))
    assert lr_factor("cosine", 1.7) == pytest.approx(LR_FLOOR)  # a batch past the budget
    assert {lr_factor("constant", p) for p in (0.0, 0.5, 1.0)} == {1.0}
    data = generate(make_vehicle("asv"), 600, seed=0)
    m = HybridSurrogate(make_vehicle("asv"), SurrogateConfig("asv"))
    with pytest.raises(ValueError, match="unknown lr schedule 'step'"):
        train(m, data, data, TrainConfig(max_epochs=1, lr_schedule="step"), progress=False)


def test_train_cli_smoke(tmp_path, capsys) -> None:
    out = tmp_path / "asv.pt"
    rc = main(
        [
            "train",
            "--platform",
            "asv",
            "--transitions",
            "3000",
            "--max-epochs",
            "2",
            "--out",
            str(out),
            "--no-validate",
            "--json",
        ]
    )
    card = json.loads(capsys.readouterr().out)
    assert rc == 0 and card["data"]["transitions"] == 3000 and card["train"]["epochs"] == 2
    cfg = card["train"]["config"]
    assert (cfg["lr_schedule"], cfg["max_minutes"]) == ("cosine", 24.0)  # the shipped card's
    assert card["stage_inputs"] is True and card["richardson"] is True
    assert json.loads(out.with_suffix(".json").read_text())["platform"] == "asv"
    assert load("asv", path=out).in_dim == card["in_dim"]


def _short_drift_runs(monkeypatch, runs: int = 3) -> list:
    """The drift fit on ``runs`` 10 s runs instead of 800 of 60 s; returns the (n, seed) drawn."""
    from models.training import wave_drift

    real = wave_drift.simulate_macro_trajectories
    made = []

    def short_runs(p, n, seed):
        made.append((n, seed))
        return real(p, n, seed, horizon_s=10.0)

    monkeypatch.setattr(wave_drift, "simulate_macro_trajectories", short_runs)
    monkeypatch.setattr(wave_drift, "DRIFT_RUNS", runs)
    return made


def test_hifi_data_and_finetune_smoke(tmp_path, capsys, monkeypatch) -> None:
    from models.training import pipeline

    # 10 s runs, one window each (the windows are test_macro_runs_...'s): 6x fewer serial
    # 0.01 s hi-fi steps than the fine-tune's 60 s
    monkeypatch.setattr(pipeline, "MACRO_RUN_S", 10.0)
    made = _short_drift_runs(monkeypatch)
    hifi = generate(make_vehicle("asv"), 2000, seed=0, hifi=True)
    plain = generate(make_vehicle("asv"), 2000, seed=0)
    assert hifi.states.shape == plain.states.shape
    # the surrogate sees the mean forcing, with the sea state the analytical data has none of
    assert torch.allclose(
        hifi.forcing[:, :PHYSICS_FORCING_DIM], plain.forcing[:, :PHYSICS_FORCING_DIM]
    )
    assert torch.all(plain.forcing[:, PHYSICS_FORCING_DIM:] == 0)
    hs = hifi.forcing[:, PHYSICS_FORCING_DIM : PHYSICS_FORCING_DIM + 2].norm(dim=-1)
    tp = hifi.forcing[:, PHYSICS_FORCING_DIM + 2]
    assert 0.9 < hs.max() <= 1.2 and tp.min() >= 4.0 and tp.max() <= 7.0  # _environments'
    assert (hifi.states[:, -1, :2] - plain.states[:, -1, :2]).norm(dim=-1).mean() > 0.01
    out = tmp_path / "asv-hifi.pt"
    rc = main(
        [
            "train",
            "--platform",
            "asv",
            "--hifi",
            "--transitions",
            "3000",
            "--max-epochs",
            "2",
            "--macro-run-fraction",
            "0.4",
            "--lr-schedule",
            "cosine",
            "--out",
            str(out),
            "--json",
        ]
    )
    card = json.loads(capsys.readouterr().out)
    assert rc == 0 and card["variant"] == "hifi" and card["data"]["simulator"] == "hifi"
    assert (
        set(card["before_finetune"]["rmse"])
        == set(card["validation"]["rmse"])
        == {"10", "30", "60"}
    )
    assert load("asv", path=out).in_dim == card["in_dim"]
    assert card["data"]["macro_run_fraction"] == 0.4 and card["data"]["transitions"] == 3000
    assert card["gated"] is False and load("asv", path=out).config.gated is False
    assert card["richardson"] is False  # the fine-tune drops the correction (pipeline)
    plain_dim = HybridSurrogate(make_vehicle("asv"), SurrogateConfig("asv")).in_dim
    assert card["in_dim"] == plain_dim
    assert card["train"]["config"]["lr_schedule"] == "cosine"
    cfg = card["train"]["config"]  # the fine-tune's batched rollout term, as documented
    assert {k: cfg[k] for k in pipeline.FINETUNE_ROLLOUT} == pipeline.FINETUNE_ROLLOUT
    assert cfg["weights"]["rollout"] == pipeline.FINETUNE_ROLLOUT_WEIGHT
    # the recipe's last stage: the ASV's drift with its current and wind terms, fitted
    assert made == [(3, 7777)] and card["wave_drift"]["forcing_terms"] is True
    back = load("asv", path=out)
    assert back.config.wave_drift and back.config.drift_forcing
    assert card["before_drift"]["rmse"].keys() == card["validation"]["rmse"].keys()
    with pytest.raises(SystemExit):
        main(["train", "--platform", "asv", "--hifi", "--macro-run-fraction", "1.5"])
    assert "outside [0, 1]" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="--macro-run-fraction needs --hifi"):
        main(["train", "--platform", "asv", "--macro-run-fraction", "0.5"])
    for removed in ("--sea-state", "--long-rollout", "--plan-runs", "--rollout-norm-steps"):
        with pytest.raises(SystemExit):
            main(["train", "--platform", "asv", "--hifi", removed, "1"])
        assert "unrecognized arguments" in capsys.readouterr().err


def test_macro_runs_are_whole_planner_runs_cut_into_windows() -> None:
    # 20 s runs (the fine-tune's are 60 s): the 0.01 s hi-fi steps are the test's cost
    whole = simulate_macro_runs("asv", 1200, seed=5, run_s=20.0)  # six runs
    assert whole.actions.shape == (6, 200, 2)
    r = cut_runs(whole)  # two 10 s windows each
    assert r.actions.shape == (12, 100, 2) and (r.kind == 3).all()
    assert torch.equal(r.states, generate_macro_runs("asv", 1200, seed=5, run_s=20.0).states)
    runs = r.states.reshape(6, 2, 101, -1)
    assert torch.equal(runs[:, 1:, 0], runs[:, :-1, -1])  # each window goes on from the last
    assert (runs[:, 0, 0, 3:6] == 0).all()  # a run starts at rest, as a mission does
    assert torch.equal(r.forcing[0], r.forcing[1]) and not torch.equal(r.forcing[1], r.forcing[2])
    cmds = macro_set("asv").commands(torch.float64)
    assert (r.actions.reshape(-1, 1, 2) == cmds[None]).all(-1).any(-1).all()  # macros only
    mixed = TransitionData.concat([generate(make_vehicle("asv"), 1000, seed=0, hifi=True), r])
    assert mixed.states.shape[0] == 22 and mixed.kind[-1] == 3


def test_validate_hifi_reports_the_shipped_finetune(capsys, monkeypatch) -> None:
    from models.validation import checks

    # one component check: the twelve are test_cli's and test_vehicles' (15-25 s more here)
    monkeypatch.setattr(checks, "CHECKS", checks.CHECKS[:1])
    rc = main(["validate", "--platform", "asv", "--sim", "hifi", "--json"])
    rep = json.loads(capsys.readouterr().out)["hifi"]
    assert rc == 0 and rep["after_finetune"] is not None, rep.get("note")
    b = rep["before_finetune"]["rmse"]["60"]["position_m"]
    a = rep["after_finetune"]["rmse"]["60"]["position_m"]
    assert abs(rep["reduction_60s"] - (1 - a / b)) < 1e-12
    assert a < b  # the fine-tuned residual is closer to the hi-fi simulator than physics-only


def test_validate_hifi_floor_measures_from_the_worlds_mean(capsys, monkeypatch) -> None:
    """``--floor-worlds``: distances from the extra worlds' mean, less the mean's own sampling
    error. Two fake worlds 0.5 m either side of the validation's world put their mean on it: the
    floor is 0 and a model's distance is its RMSE with 0.5^2 / (2 - 1) taken out."""
    from models.validation import checks
    from models.validation import hifi as hv

    monkeypatch.setattr(checks, "CHECKS", checks.CHECKS[:1])

    def two_worlds_around_the_validation(platform, worlds, n, seed, dt, horizon_s):
        own = hv._reference_trajectories(platform, n, seed, dt, horizon_s)[2][:, -1, :2]
        step = torch.tensor([0.5, 0.0], dtype=own.dtype)
        return torch.stack([own + step, own - step])

    monkeypatch.setattr(hv, "_world_ends", two_worlds_around_the_validation)
    assert (
        main(["validate", "--platform", "asv", "--sim", "hifi", "--floor-worlds", "2", "--json"])
        == 0
    )
    rep = json.loads(capsys.readouterr().out)["hifi"]
    fl = rep["floor"]
    assert fl["worlds"] == 2 and fl["spread_m"] == pytest.approx(0.5)
    assert fl["validation_world_m"] == 0.0 and fl["best_reduction_60s"] == 1.0
    for which in ("before_finetune", "after_finetune"):
        rmse = rep[which]["rmse"]["60"]["position_m"]
        assert fl[f"{which}_m"] == pytest.approx((rmse**2 - 0.25) ** 0.5, rel=1e-9)


@pytest.mark.parametrize("forcing", [False, True], ids=["waves", "waves+current+wind"])
def test_the_drift_fit_recovers_a_known_drift(forcing: bool) -> None:
    """Runs made by the hi-fi model with a known drift (with ``forcing``, also current and wind
    terms): the Gauss-Newton fit from zero ends them where that model does, to within a small
    share of where it started."""
    from models.sim.macro_runs import macro_trajectories
    from models.surrogate import with_wave_drift
    from models.training.wave_drift import fit_to_runs

    hifi = load("asv", "hifi")  # the shipped network, its drift left out
    base = HybridSurrogate(
        hifi.vehicle,
        replace(hifi.config, wave_drift=False, drift_forcing=False),
    ).eval()
    base.load_state_dict({k: v for k, v in hifi.state_dict().items() if k != "drift_w"})
    known = with_wave_drift(base, forcing).double()
    with torch.no_grad():
        known.drift_w.normal_(std=0.02, generator=torch.Generator().manual_seed(1))
        wind = slice(WAVE_DRIFT_FEATURES + 2, WAVE_DRIFT_FEATURES + DRIFT_FORCING_FEATURES)
        known.drift_w[:, wind] /= 20.0  # the wind's |w| w: ~20 m^2/s^2 RMS
    acts, envs, x0 = macro_trajectories("asv", 20, 5, horizon_s=20.0)
    env_f = torch.stack([e.forcing(torch.float64) for e in envs])
    with torch.no_grad():
        truth = known.rollout(x0, acts, env_f)
    m = with_wave_drift(base, forcing).double()
    rep = fit_to_runs(m, acts, env_f, truth, iterations=3, ridge=1e-9)
    assert rep["forcing_terms"] is forcing
    err = rep["runs_end_rmse_m"]
    assert err["before"] > 0.1 and err["after"] < 0.02 * err["before"], err
    assert torch.equal(m.drift_w, torch.tensor(rep["coefficients"], dtype=torch.float64))


def test_fit_drift_writes_a_checkpoint_with_its_card(tmp_path, monkeypatch, capsys) -> None:
    made = _short_drift_runs(monkeypatch)
    out = tmp_path / "asv-hifi.pt"
    args = ["fit-drift", "--platform", "asv", "--runs", "3", "--out", str(out)]
    assert main([*args, "--iterations", "1", "--json"]) == 0
    card = json.loads(capsys.readouterr().out)
    assert made == [(3, 7777)]
    assert card["wave_drift"]["runs"] == 3 and card["wave_drift"]["seed"] == 7777
    assert card["wave_drift"]["iterations"] == 1 and card["wave_drift"]["forcing_terms"]
    shipped = read_card(checkpoint_path("asv", "hifi"))
    assert card["before_drift"] == shipped["validation"] and card["data"] == shipped["data"]
    back = load("asv", "hifi", path=out)
    assert back.config.wave_drift and back.config.drift_forcing
    want = torch.tensor(card["wave_drift"]["coefficients"])
    assert want.shape == (3, WAVE_DRIFT_FEATURES + DRIFT_FORCING_FEATURES)
    assert torch.allclose(back.drift_w, want, atol=1e-6) and want.abs().max() > 0
    assert "60" in card["validation"]["rmse"]
    with pytest.raises(SystemExit):
        main(["fit-drift", "--platform", "asv", "--runs", "0"])
    with pytest.raises(SystemExit, match="fits no drift"):
        main(["fit-drift", "--platform", "auv"])


def test_the_floor_worlds_are_seeded_and_differ() -> None:
    from models.validation.hifi import _world_ends

    a = _world_ends.__wrapped__("asv", 2, 3, 7, 0.1, 2.0)
    b = _world_ends.__wrapped__("asv", 2, 3, 7, 0.1, 2.0)
    assert a.shape == (2, 3, 2) and torch.equal(a, b)
    assert (a[0] - a[1]).norm(dim=-1).min() > 0  # each world has its own current and waves


def test_the_floor_needs_two_worlds_and_the_hifi_validation(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["validate", "--platform", "asv", "--sim", "hifi", "--floor-worlds", "1"])
    assert "at least 2 worlds" in capsys.readouterr().err
    assert main(["validate", "--platform", "asv", "--floor-worlds", "3"]) == 2
    assert "--floor-worlds needs --sim hifi" in capsys.readouterr().err


@pytest.mark.parametrize("platform", ["auv", "asv"])
def test_the_rmse_tables_yaw_is_the_heading(platform) -> None:
    """The yaw column is psi's error, not the last angle's (the ASV's last angle is its
    heading-hold error)."""
    from models.validation.analytical import rmse_table

    veh = make_vehicle(platform)
    assert veh.state_names[veh.yaw_idx] == "psi"
    truth = torch.zeros(2, 601, veh.state_dim, dtype=torch.float64)
    off_heading, off_other = truth.clone(), truth.clone()
    off_heading[..., veh.yaw_idx] = 0.3
    other_angles = [i for i in veh.angle_idx if i != veh.yaw_idx]
    off_other[..., other_angles] = 0.3
    assert rmse_table(veh, off_heading, truth, 0.1)["60"]["yaw_rad"] == pytest.approx(0.3)
    assert rmse_table(veh, off_other, truth, 0.1)["60"]["yaw_rad"] == 0.0
