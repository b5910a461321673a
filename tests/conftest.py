import os

import pytest
import torch

# the smoke DAG fixtures of the pipeline modules (module scope: each module that asks builds its own)
from smoke_dag import built, repo  # noqa: F401

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def peg():
    from nodeil.tasks import get_task

    return get_task("peg_insertion")


#: the two modules that build and rerun the smoke DAG, about 3/4 of the suite's time between them
PIPELINE_MODULES = ("test_pipeline.py", "test_pipeline_faults.py")


def pytest_collection_modifyitems(items):
    """The pipeline modules first (a stable sort: every module keeps its own order). scripts/test.sh
    runs two workers, a module at a time each, and keeps this order: the two start at once, one on
    each worker, and the other modules follow on whichever worker frees first."""
    items.sort(key=lambda item: item.path.name not in PIPELINE_MODULES)
