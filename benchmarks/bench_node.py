"""Neural-ODE speed benchmark (run on demand, not in CI): python benchmarks/bench_node.py [--quick]

Measures side by side, in one process, on the real Peg Insertion demos of the last `dvc repro`
(artifacts/peg_insertion/{demos,segment}):

1. Dynamic-NODE training per iteration (time, NFE, peak RSS growth) and held-out one-step /
   8-step error after the same number of iterations, for the paper's setting (dopri5 + adjoint,
   rtol = atol = 1e-3) and faster ones; ratios against the paper's setting.
2. Control-NODE training per iteration at the paper's shape (3 x 640, N = 10) for the same
   settings (the paper's setting is timed over a few iterations only: it takes ~10 s each).
3. Achieved GFLOP/s of the default setting vs this CPU's matmul throughput at the same shapes.
4. MPC step latency at batch 1 (first action only vs the whole plan) and with many envs batched.
5. Simulator throughput (pd_ee_pose steps/s).
6. Projections: the paper profile's full protocol, and a two-worker queue sweep.

Numbers are machine-dependent; the ratios are the point.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from nodeil.config import SolverConfig  # noqa: E402
from nodeil.data.demos import load_demos  # noqa: E402
from nodeil.data.features import EnsembleFeatures  # noqa: E402
from nodeil.methods.node_il import _windows, members_of  # noqa: E402
from nodeil.models.nodes import ControlNODE, DynamicNODE  # noqa: E402
from nodeil.models.ode import WeightGradTape  # noqa: E402
from nodeil.pipeline.io import read_json  # noqa: E402
from nodeil.tasks import get_task  # noqa: E402

SETTINGS = {
    "paper: dopri5 + adjoint": SolverConfig(method="dopri5", rtol=1e-3, atol=1e-3, adjoint=True),
    "dopri5, direct backprop": SolverConfig(method="dopri5", rtol=1e-3, atol=1e-3, adjoint=False),
    "rk4 x2, direct": SolverConfig(method="rk4", steps_per_interval=2),
    "rk4 x1, direct": SolverConfig(method="rk4", steps_per_interval=1),
    "midpoint x1, direct": SolverConfig(method="midpoint", steps_per_interval=1),
    "euler x1, direct": SolverConfig(method="euler", steps_per_interval=1),
    "midpoint x1, float64": SolverConfig(method="midpoint", steps_per_interval=1, dtype="float64"),
}
PAPER, REFERENCE = "paper: dopri5 + adjoint", "dopri5, direct backprop"


def _default_setting() -> str:
    """The SETTINGS row that profiles/default.yaml's control solver is."""
    from nodeil.registries import load_params

    solver = load_params(Path(__file__).resolve().parents[1] / "profiles" / "default.yaml").control.solver
    for name, cfg in SETTINGS.items():
        key = (cfg.method, cfg.steps_per_interval, cfg.adjoint, cfg.dtype)
        if key == (solver.method, solver.steps_per_interval, solver.adjoint, solver.dtype):
            return name
    raise SystemExit(f"profiles/default.yaml's control solver {solver} is not a benchmarked setting")


DEFAULT = _default_setting()


def train_step(opt, models: tuple, loss_fn, *args) -> torch.Tensor:
    """One optimiser step on loss_fn(*args) the way nodeil.train.loop.fit takes it: WeightGradTape
    over ``models`` (the trained one first, then any frozen one it backpropagates through)."""
    opt.zero_grad()
    with WeightGradTape(*models) as tape:
        loss = loss_fn(*args)
        loss.backward()
        tape.flush()
    opt.step()
    return loss


def rollout_loss(dyn, x0, u) -> torch.Tensor:
    return dyn.rollout(x0, u).pow(2).mean()


def plan_loss(dyn, ctl, x0, g) -> torch.Tensor:
    return dyn.rollout(x0, ctl(x0, g)).pow(2).mean()


def load_data(task):
    art = Path("artifacts") / task.name
    demos = load_demos(art / "demos", task)
    seg = read_json(art / "segment" / "segments.json")
    splits = read_json(art / "segment" / "splits.json")
    return demos, [[tuple(b) for b in bb] for bb in seg["bounds"]], splits


def dyn_setup(task, demos, bounds, splits, horizon):
    members = members_of(1, len(task.skills))  # split 0, every skill
    feat = EnsembleFeatures.from_demos(task, demos, bounds, splits, members, True)
    train = _windows(demos, bounds, splits, members, horizon, "mask", "train")
    test_splits = [dict(s, val=s["test"]) for s in splits]  # held-out = split 0's *test* demos (benchmark only)
    held = _windows(demos, bounds, test_splits, members, horizon, "mask",
                    "val").subset(200, torch.Generator().manual_seed(0))
    return members, feat, train, held


def dyn_loss(model, feat, x, u, m, steps=None):
    xf, uf = feat.state(x), feat.action(u)
    n = steps or u.shape[2]
    pred = model.rollout(xf[:, :, 0], uf[:, :, :n])
    err = (pred - xf[:, :, 1:n + 1]).pow(2).mean(-1) * m[:, :, :n]
    return err.sum() / m[:, :, :n].sum()


def bench_dynamics(task, data, iters, horizon, batch=16):
    members, feat, train, held = dyn_setup(task, *data, horizon)
    ref_solver = SolverConfig(method="dopri5", rtol=1e-3, atol=1e-3)
    rows = []
    for name, solver in SETTINGS.items():
        torch.manual_seed(0)
        model = DynamicNODE(len(members), task.state_dim, 8, 320, 3, 8, solver)
        opt = torch.optim.RMSprop(model.parameters(), lr=1e-3, weight_decay=1e-4)
        gen = torch.Generator().manual_seed(0)
        n_it = iters if not solver.adjoint else max(iters // 4, 20)
        times, nfes = [], []
        for _ in range(n_it):
            x, u, m = train.sample(batch, gen)
            model.field.nfe = 0
            t0 = time.perf_counter()
            train_step(opt, (model,), dyn_loss, model, feat, x, u, m)
            times.append(time.perf_counter() - t0)
            nfes.append(model.field.nfe)
        # held-out error, always integrated with the accurate reference solver, plus its own solver
        with torch.no_grad():
            own = (float(dyn_loss(model, feat, *held, steps=1)), float(dyn_loss(model, feat, *held)))
            model.solver = ref_solver
            ref = (float(dyn_loss(model, feat, *held, steps=1)), float(dyn_loss(model, feat, *held)))
        model.solver = solver
        rows.append(dict(setting=name, iters=n_it, s_per_iter=statistics.median(times[2:]), nfe=statistics.mean(nfes),
                         one_step=own[0], multi_step=own[1],
                         one_step_ref=ref[0], multi_step_ref=ref[1], model=model))
    return rows


def control_loss(task, members, feat, dyn, ctl, x):
    x0 = x[:, :, 0]
    g = torch.stack([task.goal(x0[e], k) for e, (_, k) in enumerate(members)])
    cf = ctl(feat.state(x0), feat.goal(g, x0))
    pred = dyn.rollout(feat.state(x0), feat.action(feat.control_to_action(cf, x0)))
    return 500 * (pred - feat.state(x[:, :, 1:])).pow(2).mean()


def bench_control(task, data, iters, trained_dyn=None, horizon=10, batch=16, hidden=640, settings=SETTINGS):
    """Per-iteration time at the paper's shape; with ``trained_dyn`` also the held-out loss after
    ``iters`` iterations trained through it, integrated with the dopri5 reference (both models)."""
    members, feat, train, held = dyn_setup(task, *data, horizon)
    ref_solver = SolverConfig(method="dopri5", rtol=1e-3, atol=1e-3)
    rows = []
    for name, solver in settings.items():
        if trained_dyn is not None and solver.adjoint:
            continue  # ~20 s an iteration; its gradients match "dopri5, direct" within 0.2 % (issue 5)
        torch.manual_seed(0)
        dyn = DynamicNODE(len(members), task.state_dim, 8, 320, 3, 8, solver)
        if trained_dyn is not None:
            dyn.load_state_dict(trained_dyn.state_dict())
        for p in dyn.parameters():
            p.requires_grad_(False)
        ctl = ControlNODE(len(members), task.state_dim, 7, 8, horizon, hidden, 3, 8, solver)
        opt = torch.optim.RMSprop(ctl.parameters(), lr=1e-3)  # Table I
        gen = torch.Generator().manual_seed(0)
        n_it = iters if trained_dyn is not None else (3 if solver.adjoint
                                                      else (5 if solver.method == "dopri5" else iters))
        times = []
        for _ in range(n_it):
            x, u, m = train.sample(batch, gen)
            t0 = time.perf_counter()
            train_step(opt, (ctl, dyn), control_loss, task, members, feat, dyn, ctl, x)
            times.append(time.perf_counter() - t0)
        row = dict(setting=name, iters=n_it, s_per_iter=statistics.median(times[1:] if len(times) > 1 else times))
        if trained_dyn is not None:
            with torch.no_grad():
                row["held_out"] = float(control_loss(task, members, feat, dyn, ctl, held[0]))
                dyn.solver = ctl.solver = ref_solver
                row["held_out_ref"] = float(control_loss(task, members, feat, dyn, ctl, held[0]))
        rows.append(row)
    return rows


def _peak_rss_job(which: str, setting: str, state_dim: int, iters: int) -> float:
    """In a fresh process: peak RSS growth (MB) over ``iters`` training iterations of one model."""
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    solver = SETTINGS[setting]
    torch.manual_seed(0)
    E, B = 3, 16
    dyn = DynamicNODE(E, state_dim, 8, 320, 3, 8, solver)
    x0 = torch.randn(E, B, state_dim)
    if which == "dynamics":
        model, frozen = dyn, ()
        u, target = torch.randn(E, B, 8, 8), torch.randn(E, B, 8, state_dim)
        loss_fn = lambda: (dyn.rollout(x0, u) - target).pow(2).mean()  # noqa: E731
    else:
        for prm in dyn.parameters():
            prm.requires_grad_(False)
        model, frozen = ControlNODE(E, state_dim, 7, 8, 10, 640, 3, 8, solver), (dyn,)
        g, target = torch.randn(E, B, 7), torch.randn(E, B, 10, state_dim)
        loss_fn = lambda: (dyn.rollout(x0, model(x0, g)) - target).pow(2).mean()  # noqa: E731
    opt = torch.optim.RMSprop(model.parameters(), lr=1e-4)
    # the process's high-water mark is already set by the imports (mani_skill, sapien); reset it
    # (Linux: writing 5 to clear_refs resets VmHWM to the current RSS) and read it after training
    before = _proc_status_mb("VmRSS")
    Path("/proc/self/clear_refs").write_text("5")
    for _ in range(iters):
        train_step(opt, (model, *frozen), loss_fn)
    return _proc_status_mb("VmHWM") - before


def _proc_status_mb(key: str) -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024
    raise KeyError(key)


def bench_memory(state_dim: int) -> dict[tuple[str, str], float]:
    """Peak RSS growth of a training iteration per (model, setting), each in its own process (the
    high-water mark of one process would hide every setting below the first large one)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    out = {}
    with ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"), max_tasks_per_child=1) as ex:
        for which in ("dynamics", "control"):
            for name in SETTINGS:
                iters = 1 if (which == "control" and SETTINGS[name].adjoint) else 3
                out[which, name] = ex.submit(_peak_rss_job, which, name, state_dim, iters).result()
    return out


def mlp_flops(batch, d_in, hidden, layers, d_out):
    dims = [d_in + 1] + [hidden] * layers + [d_out]
    return sum(2 * batch * a * b for a, b in zip(dims[:-1], dims[1:]))


def _gemm_seconds(shapes: list[tuple[int, int, int, int]], reps: int = 30, stream_mb: float = 0.0) -> float:
    """Median time of torch.bmm on (E, m, k) x (E, k, n) for each shape, summed: what the GEMMs
    alone cost when nothing else runs. stream_mb = 0: the same operands every time (hot in cache);
    stream_mb > 0: cycling through that many MB of distinct right-hand operands, as an iteration
    does with its layers' weights (~26 MB with their transposes at the paper's shape)."""
    total = 0.0
    for (e, m, k, n) in shapes:
        a = torch.randn(e, m, k)
        copies = max(1, int(stream_mb * 2**20 / (4 * e * k * n))) if stream_mb else 1
        bs = [torch.randn(e, k, n) for _ in range(copies)]
        ts = []
        for i in range(max(reps, 2 * copies)):
            b = bs[i % copies]
            t0 = time.perf_counter()
            torch.bmm(a, b)
            ts.append(time.perf_counter() - t0)
        total += statistics.median(ts[3:])
    return total


def _mlp_gemms(E, batch, d_in, hidden, layers, d_out, trainable):
    """Every GEMM one MLP call costs in a training iteration: forward, input gradient, weight gradient."""
    dims = [d_in + 1] + [hidden] * layers + [d_out]
    out = []
    for a, b in zip(dims[:-1], dims[1:]):
        out += [(E, batch, a, b), (E, batch, b, a)]
        if trainable:
            out.append((E, a, batch, b))
    return out


def bench_flops(task, E=3, batch=16, horizon=10, hidden=640, setting=None):
    """Default-setting Control-NODE iteration at the paper's shape: achieved GFLOP/s against
    (a) a forward-shape bmm and (b) the same GEMMs (forward and backward shapes) timed alone."""
    torch.manual_seed(0)
    solver = SETTINGS[setting or DEFAULT]
    dyn = DynamicNODE(E, task.state_dim, 8, 320, 3, 8, solver)
    for p in dyn.parameters():
        p.requires_grad_(False)
    ctl = ControlNODE(E, task.state_dim, 7, 8, horizon, hidden, 3, 8, solver)
    x0, g = torch.randn(E, batch, task.state_dim), torch.randn(E, batch, 7)
    opt = torch.optim.RMSprop(ctl.parameters(), lr=1e-4)
    times = []
    for _ in range(12):
        ctl.field.nfe = dyn.field.nfe = 0
        t0 = time.perf_counter()
        train_step(opt, (ctl, dyn), plan_loss, dyn, ctl, x0, g)
        times.append(time.perf_counter() - t0)
    t = statistics.median(times[2:])
    ctl_in, dyn_in = 8 + 8 + task.state_dim + 7, task.state_dim + 8 + 8
    f_ctl = mlp_flops(batch, ctl_in, hidden, 3, 16) * ctl.field.nfe
    f_dyn = mlp_flops(batch, dyn_in, 320, 3, task.state_dim + 8) * dyn.field.nfe
    # forward + backward = 3x forward (the frozen dynamics backpropagates to its inputs only: 2x)
    flops = E * (3 * f_ctl + 2 * f_dyn)
    gemms = (_mlp_gemms(E, batch, ctl_in, hidden, 3, 16, True) * ctl.field.nfe
             + _mlp_gemms(E, batch, dyn_in, 320, 3, task.state_dim + 8, False) * dyn.field.nfe)
    gemm_total = sum(_gemm_seconds([sh]) * gemms.count(sh) for sh in set(gemms))
    # the iteration's own working set of weights: both models' weights plus WeightGradTape's transposes
    weights_mb = 2 * sum(prm.numel() * prm.element_size() for prm in [*ctl.parameters(), *dyn.parameters()]) / 2**20
    gemm_streamed = sum(_gemm_seconds([sh], stream_mb=weights_mb) * gemms.count(sh) for sh in set(gemms))
    a, w = torch.randn(E, batch, hidden), torch.randn(E, hidden, hidden)
    mm = []
    for _ in range(50):
        t0 = time.perf_counter()
        torch.bmm(a, w)
        mm.append(time.perf_counter() - t0)
    shape_gflops = 2 * E * batch * hidden * hidden / statistics.median(mm[5:]) / 1e9
    big = torch.randn(2048, 2048)
    t0 = time.perf_counter()
    for _ in range(5):
        big @ big
    peak = 5 * 2 * 2048**3 / (time.perf_counter() - t0) / 1e9
    return dict(s_per_iter=t, gflops=flops / t / 1e9, matmul_same_shape_gflops=shape_gflops, matmul_2048_gflops=peak,
                gemm_mix_gflops=flops / gemm_total / 1e9, gemm_seconds=gemm_total,
                gemm_streamed_gflops=flops / gemm_streamed / 1e9, weights_mb=weights_mb)


def bench_ensemble(task, E=15, batch=16, horizon=8, hidden=256):
    """One batched ensemble of E members vs E separate one-member models, same total work."""
    solver = SETTINGS[DEFAULT]

    def iteration_time(members, n_models):
        torch.manual_seed(0)
        pairs = []
        for _ in range(n_models):
            dyn = DynamicNODE(members, task.state_dim, 8, 320, 3, 8, solver)
            for p in dyn.parameters():
                p.requires_grad_(False)
            pairs.append((dyn, ControlNODE(members, task.state_dim, 7, 8, horizon, hidden, 3, 8, solver)))
        opts = [torch.optim.RMSprop(c.parameters(), lr=1e-4) for _, c in pairs]
        x0, g = torch.randn(members, batch, task.state_dim), torch.randn(members, batch, 7)
        ts = []
        for _ in range(6):
            t0 = time.perf_counter()
            for (dyn, ctl), opt in zip(pairs, opts):
                train_step(opt, (ctl, dyn), plan_loss, dyn, ctl, x0, g)
            ts.append(time.perf_counter() - t0)
        return statistics.median(ts[1:])

    return {"ensemble": iteration_time(E, 1), "separate": iteration_time(1, E)}


def bench_mpc(task, data):
    from nodeil.methods.node_il import NodeILPolicy

    path = Path("artifacts") / task.name / "control" / "control_node.pt"
    pol = NodeILPolicy(task, path, 0)
    x = data[0][0].states[0]
    out = {}
    for name, steps in (("first action only", 1), ("whole plan", None)):
        model, feat = pol._member(0)
        xt = torch.tensor(x, dtype=torch.float32).reshape(1, 1, -1)
        g = task.goal(xt, 0)
        ts = []
        with torch.no_grad():
            for _ in range(200):
                t0 = time.perf_counter()
                feat.control_to_action(model(feat.state(xt), feat.goal(g, xt), steps=steps), xt)
                ts.append(time.perf_counter() - t0)
        out[f"batch1 {name} ms"] = 1000 * statistics.median(ts[10:])
    model, feat = pol._member(0)
    xb = torch.tensor(np.stack([d.states[0] for d in data[0]]), dtype=torch.float32).reshape(1, -1, task.state_dim)
    ts = []
    with torch.no_grad():
        for _ in range(50):
            t0 = time.perf_counter()
            model(feat.state(xb), feat.goal(task.goal(xb, 0), xb), steps=1)
            ts.append(time.perf_counter() - t0)
    out[f"batch{xb.shape[1]} first action ms per env"] = 1000 * statistics.median(ts[5:]) / xb.shape[1]
    return out


def bench_sim(task, steps=200, reward_mode="none"):
    env = task.make_env("pd_ee_pose", steps + 10, reward_mode=reward_mode)
    env.reset(seed=0)
    x = task.state(env)
    u = task.tcp_action_from_state(x, 1.0)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(task.env_action(env, u))
        task.state(env)
    env.close()
    return steps / (time.perf_counter() - t0)


def ensemble_iteration(task, E, threads, solver, dyn_horizon=1, ctl_horizon=10, batch=16, iters=4):
    """Seconds per training iteration of one E-member Dynamic-NODE and one E-member Control-NODE
    ensemble at the paper's widths (320 / 640) and horizons: what the paper profile's stages run."""
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    dyn = DynamicNODE(E, task.state_dim, 8, 320, 3, 8, solver)
    opt = torch.optim.RMSprop(dyn.parameters(), lr=1e-4)
    x0, u = torch.randn(E, batch, task.state_dim), torch.randn(E, batch, dyn_horizon, 8)
    out = {}
    for which in ("dynamics", "control"):
        if which == "control":
            for prm in dyn.parameters():
                prm.requires_grad_(False)
            ctl = ControlNODE(E, task.state_dim, 7, 8, ctl_horizon, 640, 3, 8, solver)
            opt = torch.optim.RMSprop(ctl.parameters(), lr=1e-4)
            g = torch.randn(E, batch, 7)
        ts = []
        for _ in range(iters + 1 if iters else 1):
            t0 = time.perf_counter()
            if which == "dynamics":
                train_step(opt, (dyn,), rollout_loss, dyn, x0, u)
            else:
                train_step(opt, (ctl, dyn), plan_loss, dyn, ctl, x0, g)
            ts.append(time.perf_counter() - t0)
        # iters=0: one untimed-warm-up-free iteration (the adjoint's ~100 s)
        out[which] = statistics.median(ts[1:] or ts)
    torch.set_num_threads(1)
    return out


def queue_projection(stage_times: Path, changed: str = "control"):
    """Wall time of a two-experiment `dvc exp run --queue` sweep over a control.* param, two workers.

    From the default run's measured per-stage times: each experiment reruns ``changed`` and every
    stage downstream of it; the two run side by side, each on one core, so each stage takes about
    twice its 2-core wall time (its jobs ran on both cores) and the pair finishes together."""
    import pandas as pd

    if not stage_times.exists():
        return None
    t = pd.read_csv(stage_times) if stage_times.suffix == ".csv" else None
    if t is None:
        return None
    # the stages that declare the control params section or read the control stage's outputs (dvc.yaml)
    downstream = {"control": ["control", "gp_il", "evaluate", "ablate", "sweep", "report"]}[changed]
    rerun = float(t[t["stage"].isin(downstream)]["wall_seconds"].sum())
    return dict(rerun_s=rerun, two_experiments_two_workers_s=2 * rerun, sequential_two_cores_s=2 * rerun)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer iterations (a smoke run of the benchmark)")
    ap.add_argument("--only", choices=["memory", "queue", "flops"], help="print one cheap section and stop")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    task = get_task("peg_insertion")
    if args.only:
        {"memory": print_memory, "queue": print_queue, "flops": print_flops}[args.only](task)
        return
    data = load_data(task)
    iters = 40 if args.quick else 300
    print(f"default setting (profiles/default.yaml): {DEFAULT}")

    print(f"\n== 1. Dynamic-NODE training, 3 members (split 0's skills), batch 16, 8-step rollouts, "
          f"{iters} iterations ==")
    rows = bench_dynamics(task, data, iters, horizon=8)
    by = {r["setting"]: r for r in rows}
    paper, ref = by[PAPER], by[REFERENCE]
    print(f"{'setting':28s} {'s/iter':>8s} {'speed-up':>8s} {'NFE':>6s} {'1-step':>8s} {'8-step':>8s} "
          f"{'1-step@ref':>10s} {'8-step@ref':>10s} {'within 10% of dopri5':>20s}")
    ok_dyn = {}
    for r in rows:
        ok = r["one_step_ref"] <= 1.1 * ref["one_step_ref"] and r["multi_step_ref"] <= 1.1 * ref["multi_step_ref"]
        ok_dyn[r["setting"]] = ok or r["setting"] == PAPER
        verdict = ("(reference)" if r["setting"] == REFERENCE else f"(n/a: {r['iters']} its)" if r["setting"] == PAPER
                   else "yes" if ok else "NO")
        print(f"{r['setting']:28s} {r['s_per_iter']:8.4f} {paper['s_per_iter'] / r['s_per_iter']:7.1f}x "
              f"{r['nfe']:6.1f} {r['one_step']:8.5f} {r['multi_step']:8.5f} {r['one_step_ref']:10.5f} "
              f"{r['multi_step_ref']:10.5f} {verdict:>20s}")
    print("(errors: held-out feature MSE on split 0's test demos after the same iterations; '@ref' = the trained model "
          "integrated with dopri5 rtol=atol=1e-3; the adjoint row trains fewer iterations, its errors are not "
          "comparable; its gradients equal direct backprop's within 0.2 %, so 'dopri5, direct' is the paper setting's "
          "accuracy)")

    citers = 15 if args.quick else 150
    print(f"\n== 2. Control-NODE training, paper shape (3 x 640, N = 10), 3 members, batch 16, {citers} iterations "
          f"through the trained 'dopri5, direct' Dynamic-NODE ==")
    crow = bench_control(task, data, citers, trained_dyn=ref["model"])
    (cpaper,) = bench_control(task, data, 3, settings={PAPER: SETTINGS[PAPER]})
    cref = next(r for r in crow if r["setting"] == REFERENCE)
    print(f"{'setting':28s} {'s/iter':>8s} {'speed-up':>8s} {'held-out':>9s} {'held-out@ref':>12s} "
          f"{'within 10% of dopri5':>20s}")
    print(f"{PAPER:28s} {cpaper['s_per_iter']:8.3f} {1.0:7.1f}x {'':>9s} {'':>12s} {'(timed over 3 its)':>20s}")
    ok_ctl = {PAPER: True}
    for r in crow:
        ok = r["held_out_ref"] <= 1.1 * cref["held_out_ref"]
        ok_ctl[r["setting"]] = ok
        print(f"{r['setting']:28s} {r['s_per_iter']:8.3f} {cpaper['s_per_iter'] / r['s_per_iter']:7.1f}x "
              f"{r['held_out']:9.4f} {r['held_out_ref']:12.4f} "
              f"{'(reference)' if r['setting'] == REFERENCE else 'yes' if ok else 'NO':>20s}")
    print("(held-out = the Control-NODE loss, 500 x state MSE through the Dynamic-NODE, on split 0's test windows; "
          "'@ref' = both models integrated with dopri5 rtol=atol=1e-3)")
    eligible = [n for n in SETTINGS if ok_dyn.get(n) and ok_ctl.get(n) and n != PAPER]
    fastest = min(eligible, key=lambda n: by[n]["s_per_iter"]
                  + next(r["s_per_iter"] for r in crow if r["setting"] == n))
    print(f"fastest setting within 10 % of dopri5 on both models: {fastest}; the default profile uses: {DEFAULT}")
    dflt_c = next(r for r in crow if r["setting"] == DEFAULT)
    print("speed-up of the default over the paper's setting: Dynamic-NODE "
          f"{paper['s_per_iter'] / by[DEFAULT]['s_per_iter']:.0f}x, Control-NODE "
          f"{cpaper['s_per_iter'] / dflt_c['s_per_iter']:.0f}x")

    print_memory(task)

    print_flops(task)

    print("\n== 3b. 15 (split, skill) models: one batched ensemble vs 15 separate models (default widths) ==")
    for threads in (1, 2):
        torch.set_num_threads(threads)
        e = bench_ensemble(task)
        print(f"{threads} thread(s): ensemble {e['ensemble']:.3f} s/iter, separate {e['separate']:.3f} s/iter "
              f"-> ensemble is {e['separate'] / e['ensemble']:.2f}x the speed")
    torch.set_num_threads(1)

    print("\n== 4. MPC control-step latency (trained default Control-NODE) ==")
    for k, v in bench_mpc(task, data).items():
        print(f"{k:40s} {v:8.3f}")

    print("\n== 5. Simulator ==")
    for mode in ("normalized_dense", "none"):
        print(f"pd_ee_pose steps/s incl. state read-out, reward {mode!r}: {bench_sim(task, reward_mode=mode):.1f}")

    print("\n== 6. Projections: the paper profile's protocol (5 splits, every skill, 10k iterations, batch 16, "
          "Dynamic-NODE 3 x 320 one-step, Control-NODE 3 x 640 N = 10), one ensemble per task and model ==")
    from nodeil.tasks import task_names

    members = {n: 5 * len(get_task(n).skills) for n in task_names()}
    print("members per task:", members, "=", sum(members.values()))
    for label, solver, its in (("paper setting (dopri5 + adjoint)", SETTINGS[PAPER], 0),
                               (f"default setting ({DEFAULT})", SETTINGS[DEFAULT], 3 if args.quick else 5)):
        for threads in ((1,) if solver.adjoint else (1, 2)):
            per = {E: ensemble_iteration(task, E, threads, solver, iters=its) for E in sorted(set(members.values()))}
            hours = sum((per[E]["dynamics"] + per[E]["control"]) * 10_000 for E in members.values()) / 3600
            detail = ", ".join(f"E={E}: dyn {v['dynamics']:.3f} + ctl {v['control']:.3f} s/iter"
                               for E, v in per.items())
            print(f"{label}, {threads} thread(s): {hours:8.1f} h = {hours / 24:.2f} days   ({detail})")
    print_queue(task)


def print_flops(task) -> None:
    for setting in dict.fromkeys([DEFAULT, "rk4 x1, direct"]):
        print(f"\n== 3. Achieved throughput: Control-NODE 3 x 640, N = 10, {setting}"
              f"{' (default)' if setting == DEFAULT else ''} ==")
        f = bench_flops(task, setting=setting)
        print(f"{f['gflops']:.1f} GFLOP/s achieved ({f['s_per_iter'] * 1000:.0f} ms/iter)")
        print(f"  vs the same GEMMs (forward and backward shapes) timed alone, operands hot in cache: "
              f"{f['gemm_mix_gflops']:.1f} GFLOP/s -> {100 * f['gflops'] / f['gemm_mix_gflops']:.0f} %")
        print(f"  vs the same GEMMs cycling through {f['weights_mb']:.0f} MB of right-hand operands (the iteration's "
              f"weights and their transposes): {f['gemm_streamed_gflops']:.1f} GFLOP/s -> "
              f"{100 * f['gflops'] / f['gemm_streamed_gflops']:.0f} %")
        print(f"  vs a forward-shape bmm (3, 16, 640) x (3, 640, 640): {f['matmul_same_shape_gflops']:.1f} GFLOP/s -> "
              f"{100 * f['gflops'] / f['matmul_same_shape_gflops']:.0f} %")
        print(f"  vs a large 2048^2 matmul: {f['matmul_2048_gflops']:.1f} GFLOP/s -> "
              f"{100 * f['gflops'] / f['matmul_2048_gflops']:.0f} %")


def print_memory(task) -> None:
    print("\n== 2b. Peak memory: RSS growth over training iterations (peak minus before), "
          "each setting in a fresh process ==")
    mem = bench_memory(task.state_dim)
    print(f"{'setting':28s} {'Dynamic-NODE MB':>16s} {'Control-NODE MB':>16s}   (shapes of sections 1 and 2)")
    for name in SETTINGS:
        print(f"{name:28s} {mem['dynamics', name]:16.1f} {mem['control', name]:16.1f}")


def print_queue(task) -> None:
    q = queue_projection(Path("timings") / "stage_times.csv")
    if q:
        print(f"dvc exp run --queue, two experiments over a control.* param, `dvc queue start -j 2`: each reruns "
              f"control, gp_il, evaluate, ablate, sweep, report ({q['rerun_s'] / 60:.1f} min of 2-core stage time in "
              f"the default run); side by side on one core each: ~{q['two_experiments_two_workers_s'] / 60:.0f} min "
              f"for both (the same as one after the other on both cores)")
    else:
        print("(no timings/stage_times.csv: run dvc repro, then python -m nodeil.pipeline.timings, "
              "for the queue projection)")


if __name__ == "__main__":
    main()
