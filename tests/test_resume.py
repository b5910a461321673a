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
        "import time, sys\nfrom nodeil.io import atomic_path\n"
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
    from nodeil.io import atomic_path

    with atomic_path(target) as tmp:
        tmp.write_bytes(b"done")
    assert target.read_bytes() == b"done"
