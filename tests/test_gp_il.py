"""GP-IL: the GP dynamics model against gpytorch and a known linear system, its gradients, padding,
determinism, checkpoints, Table IV's error metric on constructed rollouts, and a Peg Insertion
train -> evaluate round trip."""

import dataclasses
from pathlib import Path

import gpytorch
import numpy as np
import pytest
import torch
from synthetic_demos import random_walk_demos

from nodeil.config import OptimConfig
from nodeil.data.demos import Demo
from nodeil.methods import load_policy
from nodeil.methods.gp_il import (
    CONTROL_FILE,
    GP_FILE,
    GPILConfig,
    fit_gp_il,
    load_gp,
    open_loop_errors,
    table4,
)
from nodeil.methods.node_il import CheckpointError, ControlConfig, DynamicsConfig, fit_dynamics
from nodeil.models.gp import GPDynamics, GPFitOptions, _Hyper, fit_gp_dynamics, neg_mll


def _linear_system(E=2, n=60, D=3, U=2, noise=0.01, seed=0):
    g = torch.Generator().manual_seed(seed)
    A = torch.randn(D, D, generator=g) * 0.1
    B = torch.randn(U, D, generator=g) * 0.3
    x, u = torch.randn(E, n, D, generator=g), torch.randn(E, n, U, generator=g)
    xn = x + x @ A + u @ B + noise * torch.randn(E, n, D, generator=g)
    return A, B, x, u, xn, g


def _gpytorch_reference(m: GPDynamics, y: torch.Tensor):
    """gpytorch's batch exact GP over (E, D) outputs with m's (shared) hyperparameters."""
    E, D, n = y.shape
    z = m.train_z.unsqueeze(1).expand(E, D, n, -1)
    batch = torch.Size([E, D])

    class Ref(gpytorch.models.ExactGP):
        def __init__(self, lik):
            super().__init__(z, y, lik)
            self.mean_module = gpytorch.means.ConstantMean(batch_shape=batch)
            self.covar_module = gpytorch.kernels.ScaleKernel(
                gpytorch.kernels.RBFKernel(ard_num_dims=z.shape[-1], batch_shape=batch), batch_shape=batch)

        def forward(self, x):
            return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))

    lik = gpytorch.likelihoods.GaussianLikelihood(batch_shape=batch,
                                                  noise_constraint=gpytorch.constraints.GreaterThan(1e-6))
    ref = Ref(lik).double()
    ref.covar_module.base_kernel.lengthscale = m.lengthscale[:, None, None, :].expand(E, D, 1, -1)
    ref.covar_module.outputscale = m.outputscale[:, None].expand(E, D)
    ref.mean_module.constant = m.const
    lik.noise = m.noise[:, None, None].expand(E, D, 1)
    return ref, lik, z


def _targets(m: GPDynamics, x, xn):
    return ((xn.double() - x.double() - m.mean_dx[:, None]) / m.std_dx[:, None]).transpose(1, 2).contiguous()


def test_gp_mean_and_likelihood_equal_gpytorchs():
    _, _, x, u, xn, g = _linear_system()
    m, _ = fit_gp_dynamics(x, u, xn, GPFitOptions(iterations=15, lr=0.1), 0)
    y = _targets(m, x, xn)
    ref, lik, z = _gpytorch_reference(m, y)
    zt = torch.randn(2, 7, 5, generator=g, dtype=torch.float64)
    ref.eval()
    with torch.no_grad(), gpytorch.settings.fast_pred_var(False), gpytorch.settings.max_cholesky_size(10**6):
        want = ref(zt.unsqueeze(1).expand(2, 3, 7, 5)).mean.transpose(1, 2)
    torch.testing.assert_close(m.mean_delta(zt), want, rtol=1e-6, atol=1e-7)
    # our objective (per member, mean over outputs) == gpytorch's exact marginal likelihood
    ref.train()
    h = _Hyper(2, 3, 5, 0.0)
    with torch.no_grad():
        h.raw_l.copy_(torch.log(torch.expm1(m.lengthscale)))
        h.raw_s.copy_(torch.log(torch.expm1(m.outputscale)))
        h.raw_n.copy_(torch.log(torch.expm1(m.noise)))
        h.const.copy_(m.const)
    with gpytorch.settings.max_cholesky_size(10**6):
        mll = gpytorch.mlls.ExactMarginalLogLikelihood(lik, ref)(ref(z), y)  # (E, D), divided by n
    ours = neg_mll(h, m.train_z, y, torch.zeros(2, 60, dtype=torch.float64), torch.full((2,), 60))
    torch.testing.assert_close(ours, -mll.mean(1).detach(), rtol=1e-6, atol=1e-8)


def test_gp_predicts_a_known_linear_system():
    A, B, x, u, xn, g = _linear_system(n=80)
    m, hist = fit_gp_dynamics(x, u, xn, GPFitOptions(iterations=60, lr=0.1), 0, val=(x, u, xn))
    assert hist[-1][1] < hist[0][1]  # the marginal likelihood improved
    xt, ut = 0.8 * torch.randn(2, 50, 3, generator=g), 0.8 * torch.randn(2, 50, 2, generator=g)
    truth = xt + xt @ A + ut @ B
    err = (m.step(xt, ut) - truth).pow(2).mean()
    still = (xt - truth).pow(2).mean()  # predicting "no change"
    assert err < 5e-4 < 0.02 * still, (float(err), float(still))


def test_gp_mean_gradient_matches_finite_differences():
    _, _, x, u, xn, g = _linear_system(n=30)
    m, _ = fit_gp_dynamics(x, u, xn, GPFitOptions(iterations=10), 0)
    x0 = torch.randn(2, 4, 3, generator=g, dtype=torch.float64)
    a = torch.randn(2, 4, 2, 2, generator=g, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda acts: m.rollout(x0, acts), (a,), eps=1e-6, atol=1e-5)


def test_padding_rows_do_not_change_a_member():
    """A member padded up to the largest member's size fits and predicts as if fitted alone."""
    _, _, x, u, xn, g = _linear_system(n=60)
    counts = torch.tensor([40, 60])
    xp, up, xnp = x.clone(), u.clone(), xn.clone()
    xp[0, 40:], up[0, 40:], xnp[0, 40:] = x[0, 0], u[0, 0], xn[0, 0]  # how gp_il pads: first-row copies
    both, hb = fit_gp_dynamics(xp, up, xnp, GPFitOptions(iterations=20), 0, counts=counts)
    alone, ha = fit_gp_dynamics(x[:1, :40], u[:1, :40], xn[:1, :40], GPFitOptions(iterations=20), 0)
    zt = torch.randn(1, 9, 5, generator=g, dtype=torch.float64)
    torch.testing.assert_close(both.select([0]).mean_delta(zt), alone.mean_delta(zt), rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(both.lengthscale[0], alone.lengthscale[0], rtol=1e-4, atol=1e-5)


# ------------------------------------------------------------------------------------ GP-IL
def _demos(peg, n=6, T=14):
    return random_walk_demos(peg, n, T, (5, 8, 11))


OPT = OptimConfig(iterations=6, val_every=3, batch_size=4, lr_schedule="cosine", grad_clip=1.0)
CCFG = ControlConfig(hidden=16, augment_dim=2, horizon=3, optim=OPT)
GCFG = GPILConfig(n_points=30, iterations=5, control_iterations=4, table4_horizon=3, table4_windows=8,
                  timing_iterations=2)


def test_gp_il_is_deterministic_and_round_trips(peg, tmp_path):
    demos, bounds, splits = _demos(peg)
    runs = []
    for name, seed in (("a", 0), ("b", 0), ("c", 1)):
        _, chist, metrics = fit_gp_il(peg, demos, bounds, splits, GCFG, CCFG, seed, tmp_path / name)
        assert metrics["control_iterations"] == 4 and chist.iteration[-1] == 4
        runs.append([torch.load(tmp_path / name / f, weights_only=False)["state_dict"]
                     for f in (GP_FILE, CONTROL_FILE)])
    for sa, sb in zip(runs[0], runs[1]):
        assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not torch.equal(runs[0][1]["encode.weight"], runs[2][1]["encode.weight"])
    # sub-ensemble view == the ensemble's member
    gp, feat, _ = load_gp(tmp_path / "a" / GP_FILE, peg)
    sub, sfeat, ck = load_gp(tmp_path / "a" / GP_FILE, peg, [(1, 2)])
    e = [tuple(mm) for mm in torch.load(tmp_path / "a" / GP_FILE, weights_only=False)["members"]].index((1, 2))
    x = torch.tensor(demos[0].states[:3], dtype=torch.float32)
    u = torch.tensor(demos[0].actions[:3], dtype=torch.float32)
    full = gp.step(feat.state(x.expand(gp.train_z.shape[0], 3, -1)), feat.action(u.expand(gp.train_z.shape[0], 3, -1)))
    torch.testing.assert_close(sub.step(sfeat.state(x[None]), sfeat.action(u[None]))[0], full[e])
    # the registry's policy
    pol = load_policy("gp_il", {"gp_il": tmp_path / "a"}, peg, 1)
    uh = pol.act(demos[0].states[0], 2)
    assert uh.shape == (8,) and np.isfinite(uh).all()
    # checkpoint validation
    with pytest.raises(CheckpointError, match="expected 'gp_dynamics'"):
        load_gp(tmp_path / "a" / CONTROL_FILE, peg)
    with pytest.raises(CheckpointError, match="no GP for"):
        load_gp(tmp_path / "a" / GP_FILE, peg, [(7, 0)])
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="unreadable"):
        load_gp(tmp_path / "bad.pt", peg)
    with pytest.raises(CheckpointError, match="missing"):
        load_policy("gp_il", {"gp_il": tmp_path / "nowhere"}, peg, 0)


def test_gp_il_budget_wins_over_the_control_nodes_per_task_iterations(peg, tmp_path):
    """control.iterations_per_task is NODE-IL's budget; GP-IL trains gp_il.control_iterations."""
    demos, bounds, splits = _demos(peg)
    ccfg = dataclasses.replace(CCFG, iterations_per_task={"peg_insertion": 9},
                               action_weight_per_task={"peg_insertion": 3.0})
    _, chist, metrics = fit_gp_il(peg, demos, bounds, splits, GCFG, ccfg, 0, tmp_path)
    assert metrics["control_iterations"] == 4 and chist.iteration[-1] == 4
    cfg = torch.load(tmp_path / CONTROL_FILE, weights_only=False)["config"]
    assert cfg["optim"]["iterations"] == 4 and cfg["action_weight"] == 3.0  # the per-task weight still applies


def test_gp_il_uses_only_the_given_train_demos(peg, tmp_path):
    demos, bounds, splits = _demos(peg)
    short = [{**s, "train": s["train"][:2]} for s in splits]
    fit_gp_il(peg, demos, bounds, short, GCFG, CCFG, 0, tmp_path)
    ck = torch.load(tmp_path / GP_FILE, weights_only=False)
    # 2 demos x skill 0's 5 steps = 10 transitions for the (split, reach) members
    assert ck["counts"][0] == 10 and ck["counts"][len(peg.skills)] == 10  # members: (split, skill) in order


def test_open_loop_errors_on_constructed_rollouts(peg):
    """A model that reproduces the demo has E_T = E_R = 0; one that shifts the TCP 1 cm along x and
    rotates it 10 deg about z has E_T = 0.01 m and E_R = 10 deg at every step."""
    from nodeil.data.features import EnsembleFeatures, MemberStats

    demos, bounds, _ = _demos(peg, n=2)
    tcp = peg.part_slice("tcp_pose")
    for d in demos:  # valid unit quaternions in the TCP slots
        d.states[:, tcp.start + 3: tcp.start + 7] = [1.0, 0, 0, 0]
    x = torch.tensor(np.stack([d.states[:4] for d in demos]), dtype=torch.float32)[None]  # (1, 2, 4, D)
    u = torch.tensor(np.stack([d.actions[:3] for d in demos]), dtype=torch.float32)[None]
    stats = MemberStats.fit(peg, 0, demos[0].states[:-1], demos[0].actions, True)
    feat = EnsembleFeatures(peg, [stats], True)
    c, s = np.cos(np.deg2rad(5.0)), np.sin(np.deg2rad(5.0))

    class Shifted:
        def __init__(self, shift: bool):
            self.shift = shift

        def rollout(self, x0, acts):
            raw = x[:, :, 1:].clone()
            if self.shift:
                raw[..., tcp.start] += 0.01
                raw[..., tcp.start + 3: tcp.start + 7] = torch.tensor([c, 0, 0, s])
            return feat.state(raw)

    zero = open_loop_errors(peg, Shifted(False), feat, x, u, torch.ones(1, 2, 3))
    off = open_loop_errors(peg, Shifted(True), feat, x, u, torch.ones(1, 2, 3))
    assert max(float(np.abs(v).max()) for v in zero.values()) < 1e-5
    np.testing.assert_allclose(off["translation_m"], 0.01, rtol=1e-4)
    np.testing.assert_allclose(off["rotation_deg"], 10.0, rtol=1e-3)
    np.testing.assert_allclose(off["final_translation_m"], 0.01, rtol=1e-4)


def test_table4_compares_both_models(peg, tmp_path):
    demos, bounds, splits = _demos(peg)
    dcfg = DynamicsConfig(hidden=16, augment_dim=2, rollout_horizon=2, optim=OPT)
    fit_dynamics(peg, demos, bounds, splits, dcfg, True, 0, tmp_path / "d.pt")
    _, _, metrics = fit_gp_il(peg, demos, bounds, splits, GCFG, CCFG, 0, tmp_path / "gp")
    t4 = table4(peg, demos, bounds, splits, tmp_path / "d.pt", tmp_path / "gp" / GP_FILE, GCFG, 0, tmp_path,
                metrics["gp_train_seconds"])
    for m in ("dynamic_node", "gp"):
        for k in ("translation_m", "rotation_deg"):
            assert np.isfinite(t4[f"{m}.E_{k}_mean"]) and t4[f"{m}.E_{k}_mean"] >= 0
        assert t4[f"{m}.train_seconds"] > 0 and t4[f"{m}.step_ms"] > 0
    assert t4["dynamic_node.train_iterations"] == 6 and t4["horizon"] == 3
    assert not (tmp_path / "timing_dynamic_node.pt").exists()


# ------------------------------------------------------------------------------------ real task
def test_real_task_train_evaluate_round_trip(peg, tmp_path):
    from nodeil.data.segment import segment_demo
    from nodeil.evaluate.rollout import RolloutOptions, evaluate_policy
    from nodeil.experts.collect import collect

    eps, _ = collect(peg, "planner", 3, 12, 400, seed_base=5000)
    demos = [Demo(seed=e.seed, states=e.states, actions=e.actions) for e in eps]
    bounds = [segment_demo(peg, d.states, d.actions, 2e-4, 0.02) for d in demos]
    splits = [{"split": 0, "train": [0, 1], "val": [], "test": [2]}]
    fit_gp_il(peg, demos, bounds, splits, GCFG, CCFG, 0, tmp_path / "gp_il")
    policy = load_policy("gp_il", {"gp_il": tmp_path / "gp_il"}, peg, 0)
    (rec,) = evaluate_policy(peg, policy, [demos[2].seed], RolloutOptions(max_steps=12, settle_tol=2e-4, threshold=0.02,
                                                                           max_tcp_step=0.02))
    assert 1 <= rec.length <= 12 and np.isfinite(rec.translation_error_m)
    assert Path(tmp_path / "gp_il" / GP_FILE).exists()
