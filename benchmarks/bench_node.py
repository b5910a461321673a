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
import dataclasses
import resource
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
from nodeil.io import read_json  # noqa: E402
from nodeil.methods.node_il import _member_stats, _windows, members_of  # noqa: E402
from nodeil.models.nodes import ControlNODE, DynamicNODE  # noqa: E402
from nodeil.tasks import get_task  # noqa: E402

SETTINGS = {
    "paper: dopri5 + adjoint": SolverConfig(method="dopri5", rtol=1e-3, atol=1e-3, adjoint=True),
    "dopri5, direct backprop": SolverConfig(method="dopri5", rtol=1e-3, atol=1e-3, adjoint=False),
    "rk4 x2, direct": SolverConfig(method="rk4", steps_per_interval=2),
    "rk4 x1, direct (default)": SolverConfig(method="rk4", steps_per_interval=1),
    "midpoint x1, direct": SolverConfig(method="midpoint", steps_per_interval=1),
    "euler x1, direct": SolverConfig(method="euler", steps_per_interval=1),
}


def maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def load_data(task):
    art = Path("artifacts") / task.name
    demos = load_demos(art / "demos", task)
    seg = read_json(art / "segment" / "segments.json")
    splits = read_json(art / "segment" / "splits.json")
    return demos, [[tuple(b) for b in bb] for bb in seg["bounds"]], splits


def dyn_setup(task, demos, bounds, splits, horizon):
    members = members_of(1, len(task.skills))  # split 0, every skill
    feat = EnsembleFeatures(task, _member_stats(task, demos, bounds, splits, members, True), True)
    train = _windows(demos, bounds, splits, members, horizon, "mask", "train")
    test_splits = [dict(s, val=s["test"]) for s in splits]  # held-out = split 0's *test* demos (benchmark only)
    held = _windows(demos, bounds, test_splits, members, horizon, "mask", "val").subset(200, torch.Generator().manual_seed(0))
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
        rss0 = maxrss_mb()
        for _ in range(n_it):
            x, u, m = train.sample(batch, gen)
            model.field.nfe = 0
            t0 = time.perf_counter()
            loss = dyn_loss(model, feat, x, u, m)
            opt.zero_grad()
            loss.backward()
            opt.step()
            times.append(time.perf_counter() - t0)
            nfes.append(model.field.nfe)
        # held-out error, always integrated with the accurate reference solver, plus its own solver
        with torch.no_grad():
            own = (float(dyn_loss(model, feat, *held, steps=1)), float(dyn_loss(model, feat, *held)))
            model.solver = ref_solver
            ref = (float(dyn_loss(model, feat, *held, steps=1)), float(dyn_loss(model, feat, *held)))
        rows.append(dict(setting=name, iters=n_it, s_per_iter=statistics.median(times[2:]), nfe=statistics.mean(nfes),
                         rss_growth_mb=maxrss_mb() - rss0, one_step=own[0], multi_step=own[1],
                         one_step_ref=ref[0], multi_step_ref=ref[1]))
    return rows


def bench_control(task, data, iters, horizon=10, batch=16, hidden=640):
    members, feat, train, _ = dyn_setup(task, *data, horizon)
    rows = []
    for name, solver in SETTINGS.items():
        torch.manual_seed(0)
        dyn = DynamicNODE(len(members), task.state_dim, 8, 320, 3, 8, solver)
        for p in dyn.parameters():
            p.requires_grad_(False)
        ctl = ControlNODE(len(members), task.state_dim, 7, 8, horizon, hidden, 3, 8, solver)
        opt = torch.optim.RMSprop(ctl.parameters(), lr=3e-4)
        gen = torch.Generator().manual_seed(0)
        n_it = 3 if solver.adjoint else (5 if solver.method == "dopri5" else iters)
        times = []
        for _ in range(n_it):
            x, u, m = train.sample(batch, gen)
            x0 = x[:, :, 0]
            g = torch.stack([task.goal(x0[e], k) for e, (_, k) in enumerate(members)])
            t0 = time.perf_counter()
            cf = ctl(feat.state(x0), feat.goal(g, x0))
            pred = dyn.rollout(feat.state(x0), feat.action(feat.control_to_action(cf, x0)))
            loss = 500 * (pred - feat.state(x[:, :, 1:])).pow(2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            times.append(time.perf_counter() - t0)
        rows.append(dict(setting=name, iters=n_it, s_per_iter=statistics.median(times[1:] if len(times) > 1 else times)))
    return rows


def mlp_flops(batch, d_in, hidden, layers, d_out):
    dims = [d_in + 1] + [hidden] * layers + [d_out]
    return sum(2 * batch * a * b for a, b in zip(dims[:-1], dims[1:]))


def bench_flops(task, E=3, batch=16, horizon=10):
    """Default-setting Control-NODE iteration: achieved GFLOP/s vs matmul throughput at its shapes."""
    torch.manual_seed(0)
    solver = SETTINGS["rk4 x1, direct (default)"]
    dyn = DynamicNODE(E, task.state_dim, 8, 320, 3, 8, solver)
    for p in dyn.parameters():
        p.requires_grad_(False)
    ctl = ControlNODE(E, task.state_dim, 7, 8, horizon, 640, 3, 8, solver)
    x0, g = torch.randn(E, batch, task.state_dim), torch.randn(E, batch, 7)
    opt = torch.optim.RMSprop(ctl.parameters(), lr=1e-4)
    times = []
    for _ in range(8):
        ctl.field.nfe = dyn.field.nfe = 0
        t0 = time.perf_counter()
        u = ctl(x0, g)
        loss = dyn.rollout(x0, u).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        times.append(time.perf_counter() - t0)
    t = statistics.median(times[2:])
    f_ctl = mlp_flops(batch, 8 + 8 + task.state_dim + 7, 640, 3, 16) * ctl.field.nfe
    f_dyn = mlp_flops(batch, task.state_dim + 8 + 8, 320, 3, task.state_dim + 8) * dyn.field.nfe
    # forward + backward ~ 3x forward (the frozen dynamics still backpropagates to its inputs: ~2x)
    flops = E * (3 * f_ctl + 2 * f_dyn)
    a, w = torch.randn(E, batch, 640), torch.randn(E, 640, 640)
    mm = []
    for _ in range(50):
        t0 = time.perf_counter()
        torch.bmm(a, w)
        mm.append(time.perf_counter() - t0)
    shape_gflops = 2 * E * batch * 640 * 640 / statistics.median(mm[5:]) / 1e9
    big = torch.randn(2048, 2048)
    t0 = time.perf_counter()
    for _ in range(5):
        big @ big
    peak = 5 * 2 * 2048**3 / (time.perf_counter() - t0) / 1e9
    return dict(s_per_iter=t, gflops=flops / t / 1e9, matmul_same_shape_gflops=shape_gflops, matmul_2048_gflops=peak)


def bench_ensemble(task, E=15, batch=16, horizon=8, hidden=256):
    """One batched ensemble of E members vs E separate one-member models, same total work."""
    solver = SETTINGS["rk4 x1, direct (default)"]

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
                loss = dyn.rollout(x0, ctl(x0, g)).pow(2).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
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


def bench_sim(task, steps=200):
    env = task.make_env("pd_ee_pose", steps + 10)
    env.reset(seed=0)
    x = task.state(env)
    u = task.tcp_action_from_state(x, 1.0)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(task.env_action(env, u))
        task.state(env)
    env.close()
    return steps / (time.perf_counter() - t0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer iterations (a smoke run of the benchmark)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    task = get_task("peg_insertion")
    data = load_data(task)
    iters = 40 if args.quick else 300

    print(f"== 1. Dynamic-NODE training, 3 members (split 0's skills), batch 16, 8-step rollouts, {iters} iterations ==")
    rows = bench_dynamics(task, data, iters, horizon=8)
    paper = rows[0]
    ref = rows[1]
    print(f"{'setting':28s} {'s/iter':>8s} {'speed-up':>8s} {'NFE':>6s} {'RSS+MB':>7s} {'1-step':>8s} {'8-step':>8s} "
          f"{'1-step@ref':>10s} {'8-step@ref':>10s} {'within 10% of dopri5':>20s}")
    for r in rows:
        ok = r["one_step_ref"] <= 1.1 * ref["one_step_ref"] and r["multi_step_ref"] <= 1.1 * ref["multi_step_ref"]
        print(f"{r['setting']:28s} {r['s_per_iter']:8.4f} {paper['s_per_iter'] / r['s_per_iter']:7.1f}x {r['nfe']:6.1f} "
              f"{r['rss_growth_mb']:7.1f} {r['one_step']:8.5f} {r['multi_step']:8.5f} {r['one_step_ref']:10.5f} "
              f"{r['multi_step_ref']:10.5f} {'yes' if ok else 'NO':>20s}")
    print("(errors: held-out feature MSE on split 0's test demos after the same iterations; '@ref' = the trained model "
          "integrated with dopri5 rtol=atol=1e-3; the adjoint row trains fewer iterations, its errors are not comparable)")

    print("\n== 2. Control-NODE training, paper shape (3 x 640, N = 10), 3 members, batch 16 ==")
    crow = bench_control(task, data, 10 if args.quick else 20)
    for r in crow:
        print(f"{r['setting']:28s} {r['s_per_iter']:8.3f} s/iter  speed-up {crow[0]['s_per_iter'] / r['s_per_iter']:7.1f}x  "
              f"(over {r['iters']} iterations)")

    print("\n== 3. Achieved throughput of the default setting (Control-NODE 640 wide, rk4 x1) ==")
    f = bench_flops(task)
    print(f"{f['gflops']:.1f} GFLOP/s achieved; matmul at the same shapes {f['matmul_same_shape_gflops']:.1f} GFLOP/s "
          f"({100 * f['gflops'] / f['matmul_same_shape_gflops']:.0f} %); large 2048^2 matmul {f['matmul_2048_gflops']:.1f} "
          f"GFLOP/s ({100 * f['gflops'] / f['matmul_2048_gflops']:.0f} %)")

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
    print(f"pd_ee_pose steps/s incl. state read-out: {bench_sim(task):.1f}")

    print("\n== 6. Projections (10k iterations, batch 16, 3 skills x 5 splits = 15 models per task, 5 tasks) ==")
    models = 15 * 5
    dyn_paper = paper["s_per_iter"] / 3 * 10_000 * models / 3600
    ctl_paper = crow[0]["s_per_iter"] / 3 * 10_000 * models / 3600
    dyn_fast = rows[3]["s_per_iter"] / 3 * 10_000 * models / 3600
    ctl_fast = crow[3]["s_per_iter"] / 3 * 10_000 * models / 3600
    print(f"paper setting:   Dynamic-NODE {dyn_paper:8.1f} h + Control-NODE {ctl_paper:8.1f} h = {(dyn_paper + ctl_paper) / 24:.1f} days (1 core)")
    print(f"default setting: Dynamic-NODE {dyn_fast:8.1f} h + Control-NODE {ctl_fast:8.1f} h = {dyn_fast + ctl_fast:.1f} h (1 core), "
          f"{(dyn_fast + ctl_fast) / 2:.1f} h on 2 cores (2 processes)")
    _ = dataclasses


if __name__ == "__main__":
    main()
