import os

import pytest
import torch

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def peg():
    from nodeil.tasks import get_task

    return get_task("peg_insertion")
