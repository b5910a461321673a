"""Registered policy models hold no pickled code (MLflow models-from-code), their files are hashed
into the registry record, and nodeil's loader refuses a tampered model before running any of it."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from nodeil.pipeline.model_store import (
    TamperedModelError,
    load_checked_model,
    model_digest,
    save_policy_model,
    state_columns,
)


@pytest.fixture(scope="module")
def bc_model(peg, tmp_path_factory):
    from synthetic_demos import random_walk_demos

    from nodeil.methods import fit_method, get_method
    from nodeil.pipeline.profile import load_profile

    demos, bounds, splits = random_walk_demos(peg, 6, 20, (5, 10, 15))
    tmp = tmp_path_factory.mktemp("bc")
    fit = fit_method("bc", peg, demos, bounds, splits, load_profile("smoke"), 0, tmp / "bc")
    frame = pd.DataFrame([demos[0].states[0], demos[0].states[-1]], columns=state_columns(peg.state_dim))
    frame["skill"] = [0, len(peg.skills) - 1]
    policy = get_method("bc").load(fit.artifacts, peg, 0)
    expected = np.stack([policy.act(r[:-1], int(r[-1])) for r in frame.to_numpy()])
    return fit.artifacts, frame, expected


def _save(tmp_path, peg, artifacts, name="model"):
    save_policy_model(tmp_path / name, peg.name, "bc", artifacts, 0, peg.state_dim, ["nodeil"])
    return tmp_path / name


def test_the_model_holds_no_pickle_and_its_digest_is_stable(tmp_path, peg, bc_model):
    artifacts, frame, expected = bc_model
    a, b = _save(tmp_path, peg, artifacts, "a"), _save(tmp_path, peg, artifacts, "b")
    assert not list(a.rglob("*.pkl")) and "python_model.pkl" not in (a / "MLmodel").read_text()
    assert (a / "mlflow_policy.py").exists()
    assert model_digest(a) == model_digest(b)  # registry/<task>.json is byte-identical on a rerun
    got = load_checked_model(str(a), model_digest(a)).predict(frame)
    assert np.array_equal(got, expected)


def test_a_replaced_code_file_is_refused_before_it_runs(tmp_path, peg, bc_model):
    artifacts, _, _ = bc_model
    model = _save(tmp_path, peg, artifacts)
    digest = model_digest(model)
    marker = tmp_path / "model_code_ran"
    (model / "mlflow_policy.py").write_text(f"import pathlib\npathlib.Path({str(marker)!r}).touch()\n")
    with pytest.raises(TamperedModelError, match="mlflow_policy.py differ from the hashes"):
        load_checked_model(str(model), digest)
    assert not marker.exists()


def test_a_tampered_checkpoint_or_an_added_file_is_refused(tmp_path, peg, bc_model):
    artifacts, _, _ = bc_model
    model = _save(tmp_path, peg, artifacts)
    digest = model_digest(model)
    ck = next(p for p in (model / "artifacts").rglob("*.pt"))
    data = bytearray(ck.read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte
    ck.write_bytes(bytes(data))
    with pytest.raises(TamperedModelError, match=r"artifacts/.*\.pt differ"):
        load_checked_model(str(model), digest)
    model2 = _save(tmp_path, peg, artifacts, "model2")
    (model2 / "python_model.pkl").write_bytes(b"x")
    with pytest.raises(TamperedModelError, match="python_model.pkl differ"):
        load_checked_model(str(model2), model_digest(_save(tmp_path, peg, artifacts, "clean")))
