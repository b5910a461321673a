"""The ODE core against oracles: a linear ODE's matrix exponential, gradcheck, adjoint == direct."""

import pytest
import torch
from torch import nn

from nodeil.config import SolverConfig
from nodeil.models.nodes import ControlNODE, DynamicNODE
from nodeil.models.ode import EnsembleLinear, TimeMLP, WeightGradTape, solve


class Linear(nn.Module):
    def __init__(self, A):
        super().__init__()
        self.A = nn.Parameter(A)

    def forward(self, t, z):
        return z @ self.A.T


def _linear_error(method, steps):
    A = torch.tensor([[0.0, 1.0], [-2.0, -0.3]], dtype=torch.float64)
    z0 = torch.randn(5, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    times = torch.linspace(0, 2, 3, dtype=torch.float64)
    cfg = SolverConfig(method=method, steps_per_interval=steps, rtol=1e-10, atol=1e-10)
    with torch.no_grad():
        zs = solve(Linear(A), z0, times, cfg)
    exact = torch.stack([z0 @ torch.linalg.matrix_exp(A * t).T for t in times])
    return float((zs - exact).abs().max())


def test_dopri5_matches_matrix_exponential():
    assert _linear_error("dopri5", 1) < 1e-8


@pytest.mark.parametrize("method,order", [("euler", 1), ("midpoint", 2), ("rk4", 4)])
def test_fixed_step_solvers_converge_at_their_order(method, order):
    """Halving the step must cut the error by ~2**order against the analytic solution."""
    e1, e2 = _linear_error(method, 8), _linear_error(method, 16)
    assert e2 < e1
    assert abs(torch.log2(torch.tensor(e1 / e2)).item() - order) < 0.3


def test_adjoint_gradients_match_direct_backprop():
    # smooth field: the continuous adjoint and discretise-then-differentiate agree to tolerance
    torch.manual_seed(1)
    grads = _grads(smooth=True, tol=1e-10)
    assert (grads[0] - grads[1]).norm() / grads[1].norm() < 1e-6
    # the paper's ReLU field is only piecewise smooth: agreement to ~0.3 % (measured 0.2 % when the project was set up)
    grads = _grads(smooth=False, tol=1e-7)
    assert (grads[0] - grads[1]).norm() / grads[1].norm() < 1e-2


def _grads(smooth, tol):
    torch.manual_seed(1)
    model = DynamicNODE(2, 4, 3, hidden=16, layers=2, augment=2).double()
    model.field.mlp.smooth = smooth
    x, u = torch.randn(2, 5, 4, dtype=torch.float64), torch.randn(2, 5, 3, dtype=torch.float64, requires_grad=True)
    out = []
    for adjoint in (False, True):
        model.solver = SolverConfig(method="dopri5", rtol=tol, atol=tol, adjoint=adjoint, max_num_steps=100000)
        model.zero_grad()
        u.grad = None
        model.step(x, u).pow(2).sum().backward()
        out.append(torch.cat([p.grad.flatten() for p in model.parameters()] + [u.grad.flatten()]))
    return out


def test_gradcheck_dynamic_and_control_node():
    torch.manual_seed(2)
    dyn = DynamicNODE(1, 3, 2, hidden=8, layers=2, augment=1, solver=SolverConfig(method="rk4")).double()
    x = torch.randn(1, 2, 3, dtype=torch.float64, requires_grad=True)
    u = torch.randn(1, 2, 2, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: dyn.step(a, b), (x, u))
    ctl = ControlNODE(1, 3, 2, 2, horizon=3, hidden=8, layers=2, augment=1, solver=SolverConfig(method="rk4")).double()
    g = torch.randn(1, 2, 2, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: ctl(a, b), (x, g))


def test_shapes_and_augmentation():
    dyn = DynamicNODE(3, 22, 8, hidden=32, layers=3, augment=5)
    x, u = torch.randn(3, 7, 22), torch.randn(3, 7, 8)
    assert dyn.step(x, u).shape == (3, 7, 22)
    assert dyn.rollout(x, torch.randn(3, 7, 4, 8)).shape == (3, 7, 4, 22)
    # the MLP integrates [x, a] (22 + 5) conditioned on u (8), plus time
    assert dyn.field.mlp.hidden[0].weight.shape == (3, 22 + 5 + 8 + 1, 32)
    ctl = ControlNODE(3, 22, 7, 8, horizon=6, hidden=32, layers=3, augment=4)
    out = ctl(x, torch.randn(3, 7, 7))
    assert out.shape == (3, 7, 6, 8)
    assert ctl.zdim == 8 + 4
    # MPC's "solve only to the first action" gives the same u_0 as the full plan (fixed-step solver)
    assert torch.allclose(ctl(x, torch.zeros(3, 7, 7), steps=1)[:, :, 0], ctl(x, torch.zeros(3, 7, 7))[:, :, 0],
                          atol=1e-6)


def test_ensemble_members_are_independent_models():
    torch.manual_seed(3)
    lin = EnsembleLinear(4, 5, 6)
    x = torch.randn(4, 3, 5)
    y = lin(x)
    for e in range(4):
        assert torch.allclose(y[e], x[e] @ lin.weight[e] + lin.bias[e], atol=1e-6)
    mlp = TimeMLP(4, 5, 2, 8, 2)
    mlp(torch.tensor(0.5), x)[1].sum().backward()
    assert mlp.hidden[0].weight.grad[[0, 2, 3]].abs().sum() == 0  # only member 1 got a gradient


def _sub_models(solver=None):
    torch.manual_seed(5)
    return (DynamicNODE(4, 6, 8, hidden=16, layers=2, augment=3, solver=solver),
            ControlNODE(4, 6, 5, 8, horizon=3, hidden=16, layers=2, augment=3, solver=solver))


@pytest.mark.parametrize("adjoint", [False, True])
def test_member_and_select_equal_the_ensembles_slices(adjoint):
    dyn, ctl = _sub_models(SolverConfig(adjoint=adjoint))
    x, u, g = torch.randn(4, 7, 6), torch.randn(4, 7, 2, 8), torch.randn(4, 7, 5)
    with torch.no_grad():
        roll, plan = dyn.rollout(x, u), ctl(x, g)
        for e in range(4):
            torch.testing.assert_close(dyn.member(e).rollout(x[e:e + 1], u[e:e + 1]), roll[e:e + 1], rtol=1e-6,
                                       atol=1e-7)
            torch.testing.assert_close(ctl.member(e)(x[e:e + 1], g[e:e + 1]), plan[e:e + 1], rtol=1e-6, atol=1e-7)
        idx = [3, 1]  # a sub-ensemble, in the order asked for
        torch.testing.assert_close(dyn.select(idx).rollout(x[idx], u[idx]), roll[idx], rtol=1e-6, atol=1e-7)
        torch.testing.assert_close(ctl.select(idx)(x[idx], g[idx]), plan[idx], rtol=1e-6, atol=1e-7)
    for model in (dyn, ctl):
        one = model.member(2)
        assert one.solver == model.solver and one.training == model.training
        for k, v in one.state_dict().items():  # a copy: editing the member leaves the ensemble alone
            assert v.shape[0] == 1 or k == "_t01", k
        with torch.no_grad():
            next(one.parameters()).add_(1.0)
        assert not torch.equal(next(one.parameters()), next(model.parameters())[2:3])


def test_member_draws_the_rng_as_building_a_one_member_model_does():
    """The policy builds its one-member views after seeding nothing: what it draws must stay what
    constructing a ControlNODE(1, ...) draws, or later draws (and byte-identical runs) would move."""
    _, ctl = _sub_models()
    torch.manual_seed(9)
    ctl.member(1)
    after_member = torch.rand(3)
    torch.manual_seed(9)
    ControlNODE(1, 6, 5, 8, horizon=3, hidden=16, layers=2, augment=3)
    assert torch.equal(after_member, torch.rand(3))


def test_step_budget_exhaustion_is_a_clear_error():
    class Stiff(nn.Module):
        def forward(self, t, z):
            return -1e6 * z

    with pytest.raises(FloatingPointError, match="max_num_steps"):
        solve(Stiff(), torch.ones(1, 2), torch.tensor([0.0, 1.0]),
              SolverConfig(method="dopri5", rtol=1e-9, atol=1e-9, max_num_steps=5))


def _control_through_dynamics_grads(taped: bool, adjoint: bool = False):
    """Gradients of a Control-NODE loss through a frozen Dynamic-NODE, with or without the tape."""
    torch.manual_seed(3)
    solver = SolverConfig(method="rk4", adjoint=adjoint)
    dyn = DynamicNODE(2, 5, 3, 16, 2, 2, solver).double()
    for p in dyn.parameters():
        p.requires_grad_(False)
    ctl = ControlNODE(2, 5, 2, 3, 4, 24, 3, 2, solver).double()
    x0, g, target = torch.randn(2, 6, 5).double(), torch.randn(2, 6, 2).double(), torch.randn(2, 6, 4, 5).double()
    with WeightGradTape(ctl, dyn) as tape:
        if not taped:
            tape.layers = []  # the same block, with every layer on plain autograd
            for m in list(ctl.modules()) + list(dyn.modules()):
                if isinstance(m, EnsembleLinear):
                    m.tape = None
        loss = (dyn.rollout(x0, ctl(x0, g)) - target).pow(2).mean()
        loss.backward()
        tape.flush()
    return {n: p.grad.clone() for n, p in ctl.named_parameters()}


def test_weight_grad_tape_gives_plain_autograd_gradients():
    plain, taped = _control_through_dynamics_grads(False), _control_through_dynamics_grads(True)
    assert plain.keys() == taped.keys() and len(plain) == 10
    for name in plain:
        torch.testing.assert_close(taped[name], plain[name], rtol=1e-10, atol=1e-12, msg=name)
    assert all(float(v.abs().max()) > 0 for v in taped.values())


def test_weight_grad_tape_leaves_adjoint_models_on_plain_autograd():
    """The adjoint asks autograd for parameter gradients directly: a taped layer would give zeros."""
    torch.manual_seed(0)
    dyn = DynamicNODE(1, 3, 2, 8, 2, 2, SolverConfig(method="rk4", adjoint=True))
    assert WeightGradTape(dyn).layers == []
    x0, u = torch.randn(1, 4, 3), torch.randn(1, 4, 2, 2)
    with WeightGradTape(dyn) as tape:
        dyn.rollout(x0, u).pow(2).sum().backward()
        tape.flush()
    assert all(p.grad is not None and float(p.grad.abs().max()) > 0 for p in dyn.parameters())


def test_weight_grad_tape_without_flush_writes_no_gradient():
    """An exception between backward and flush (the training loop's NaN guard) leaves .grad alone."""
    torch.manual_seed(0)
    dyn = DynamicNODE(1, 3, 2, 8, 2, 2, SolverConfig(method="rk4"))
    with pytest.raises(RuntimeError, match="stop"):
        with WeightGradTape(dyn):
            dyn.rollout(torch.randn(1, 4, 3), torch.randn(1, 4, 2, 2)).pow(2).sum().backward()
            raise RuntimeError("stop")
    assert all(p.grad is None for n, p in dyn.named_parameters() if n.endswith("weight"))
    assert all(m.tape is None for m in dyn.modules() if isinstance(m, EnsembleLinear))


def test_solver_dtype_float64_runs_the_model_in_double_and_returns_the_input_dtype():
    torch.manual_seed(0)
    f32 = DynamicNODE(2, 4, 3, 16, 2, 2, SolverConfig(method="midpoint"))
    f64 = DynamicNODE(2, 4, 3, 16, 2, 2, SolverConfig(method="midpoint", dtype="float64"))
    f64.load_state_dict(f32.state_dict())  # same weights, cast to double on load
    assert all(p.dtype == torch.float64 for p in f64.parameters())
    x0, u = torch.randn(2, 5, 4), torch.randn(2, 5, 3, 3)
    out32, out64 = f32.rollout(x0, u), f64.rollout(x0, u)
    assert out64.dtype == torch.float32
    exact = f32.double().rollout(x0.double(), u.double())
    assert float((out64.double() - exact).abs().max()) < 1e-6 < float((out32.double() - exact).abs().max()) * 10
    ctl = ControlNODE(2, 4, 2, 3, 5, 16, 2, 2, SolverConfig(method="midpoint", dtype="float64"))
    plan = ctl(x0, torch.randn(2, 5, 2))
    assert plan.dtype == torch.float32 and plan.shape == (2, 5, 5, 3)
