"""The code of every registered nodeil policy model (MLflow's models-from-code).

``mlflow.pyfunc.save_model(python_model=<this file>)`` copies this file into the model instead of a
cloudpickled ``PythonModel`` object: the model holds no pickled code, and loading it runs only
this file, which imports the model class from the installed ``nodeil`` package (as a package's
code runs when it is installed). nodeil's own loader checks every file's hash first
(nodeil.pipeline.model_store.load_checked_model).
"""

import mlflow

from nodeil.pipeline.model_store import PolicyModel

mlflow.models.set_model(PolicyModel())
