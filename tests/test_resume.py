"""An interrupted training run resumes from its checkpoint (weights, optimiser, RNG) and ends
bit-identical to an uninterrupted one; a SIGKILLed stage leaves no partial output behind."""

import dataclasses
import os
import signal
import subprocess
import sys
import time

import pytest
import torch

from nodeil.config import OptimConfig
from nodeil.train.loop import fit


def _problem(seed=0):
    torch.manual_seed(seed)
    model = torch.nn.Linear(3, 2)
    target = torch.nn.Linear(3, 2)
    for p in target.parameters():
        p.requires_grad_(False)

    def loss_fn(gen):
        x = torch.randn(16, 3, generator=gen)
        return (model(x) - target(x)).pow(2).mean().reshape(1)

    xv = torch.randn(64, 3, generator=torch.Generator().manual_seed(99))
    return model, loss_fn, lambda: (model(xv) - target(xv)).pow(2).mean().reshape(1)


class Interrupt(Exception):
    pass


def test_resume_after_interruption_is_identical(tmp_path):
    cfg = dataclasses.replace(OptimConfig(), iterations=12, val_every=3, lr=1e-2)
    ref_model, ref_loss, ref_val = _problem()
    fit("ref", ref_model, ref_loss, ref_val, cfg, seed=5)

    model, loss_fn, val_fn = _problem()
    calls = {"n": 0}

    def dying_loss(gen):
        calls["n"] += 1
        if calls["n"] == 8:  # dies after the checkpoint written at iteration 6
            raise Interrupt
        return loss_fn(gen)

    ckpt = tmp_path / "resume.pt"
    with pytest.raises(Interrupt):
        fit("run", model, dying_loss, val_fn, cfg, seed=5, ckpt=ckpt, fingerprint="cfg")
    assert ckpt.exists()
    model2, loss2, val2 = _problem(seed=123)  # a fresh process would start from other weights
    fit("run", model2, loss2, val2, cfg, seed=5, ckpt=ckpt, fingerprint="cfg")
    for a, b in zip(ref_model.state_dict().values(), model2.state_dict().values()):
        assert torch.equal(a, b)
    assert not ckpt.exists()  # removed once training completed


def test_sigkill_mid_stage_leaves_no_partial_output(tmp_path):
    """Kill a process in the middle of an atomic write: the target is either old or absent."""
    target = tmp_path / "out.bin"
    code = (
        "import time, sys\nfrom nodeil.pipeline.io import atomic_path\n"
        f"with atomic_path({str(target)!r}) as tmp:\n"
        "    f = open(tmp, 'wb'); f.write(b'x' * 1000); f.flush(); print('writing', flush=True); time.sleep(30)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "writing"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    time.sleep(0.1)
    assert not target.exists()
    # the temporary sibling is hidden and never read; the next run cleans and replaces it
    from nodeil.pipeline.io import atomic_path

    with atomic_path(target) as tmp:
        tmp.write_bytes(b"done")
    assert target.read_bytes() == b"done"


def _demo(seed, shift=0.0):
    import numpy as np

    rng = np.random.default_rng(seed)
    return dataclasses.make_dataclass("D", ["seed", "states", "actions"])(seed, rng.normal(size=(6, 4)) + shift,
                                                                          rng.normal(size=(5, 8)))


def test_the_fingerprint_covers_every_input_of_the_fit(tmp_path):
    """Config, frame, seed, every demo's states and actions, the skill bounds, the splits and the
    dynamics file: changing any one changes the fingerprint; the same inputs give the same one."""
    from nodeil.methods.node_il import fit_fingerprint

    dyn = tmp_path / "dynamic_node.pt"
    dyn.write_bytes(b"weights v1")
    demos, bounds, splits = [_demo(1), _demo(2)], [[(0, 5)], [(0, 5)]], [{"split": 0, "train": [0], "val": [1]}]
    base = fit_fingerprint("cfg", True, 0, demos, bounds, splits, dyn, None)
    assert base == fit_fingerprint("cfg", True, 0, [_demo(1), _demo(2)], bounds, splits, dyn, None)
    changed = [fit_fingerprint("cfg2", True, 0, demos, bounds, splits, dyn, None),
               fit_fingerprint("cfg", False, 0, demos, bounds, splits, dyn, None),
               fit_fingerprint("cfg", True, 1, demos, bounds, splits, dyn, None),
               fit_fingerprint("cfg", True, 0, [_demo(1), _demo(2, shift=1e-9)], bounds, splits, dyn, None),
               fit_fingerprint("cfg", True, 0, demos, [[(0, 4)], [(0, 5)]], splits, dyn, None),
               fit_fingerprint("cfg", True, 0, demos, bounds, [{"split": 0, "train": [1], "val": [0]}], dyn, None)]
    dyn.write_bytes(b"weights v2")
    changed.append(fit_fingerprint("cfg", True, 0, demos, bounds, splits, dyn, None))
    assert base not in changed and len(set(changed)) == len(changed)


def test_a_fit_interrupted_then_rerun_on_changed_data_starts_afresh(tmp_path, capsys):
    """The resume checkpoint of a fit on the old demos is not resumed after the demos change: the
    rerun equals an uninterrupted fit (from the same initial weights), and says no "resuming"."""
    from nodeil.methods.node_il import fit_fingerprint

    cfg = dataclasses.replace(OptimConfig(), iterations=12, val_every=3, lr=1e-2)
    bounds, splits = [[(0, 5)]], [{"split": 0, "train": [0], "val": [0]}]
    old, new = (fit_fingerprint("cfg", True, 0, [d], bounds, splits) for d in (_demo(1), _demo(1, shift=0.5)))
    model, loss_fn, val_fn = _problem()
    calls = {"n": 0}

    def dying_loss(gen):
        calls["n"] += 1
        if calls["n"] == 8:
            raise Interrupt
        return loss_fn(gen)

    ckpt = tmp_path / "resume.pt"
    with pytest.raises(Interrupt):
        fit("run", model, dying_loss, val_fn, cfg, seed=5, ckpt=ckpt, fingerprint=old)
    capsys.readouterr()
    rerun, loss2, val2 = _problem()
    fit("run", rerun, loss2, val2, cfg, seed=5, ckpt=ckpt, fingerprint=new)
    assert "resuming" not in capsys.readouterr().out
    ref, ref_loss, ref_val = _problem()
    fit("ref", ref, ref_loss, ref_val, cfg, seed=5)
    for a, b in zip(ref.state_dict().values(), rerun.state_dict().values()):
        assert torch.equal(a, b)
