import os

import pytest
import torch

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def peg():
    from nodeil.tasks import get_task

    return get_task("peg_insertion")


def pytest_collection_modifyitems(items):
    """The pipeline module first (a stable sort: every module keeps its own order). It runs the
    smoke DAG several times, about 3/4 of the suite's time; scripts/test.sh runs two workers and
    keeps this order, so it starts at once and the other modules run beside it on the second."""
    items.sort(key=lambda item: item.path.name != "test_pipeline.py")
