"""Switch params.yaml to a named profile: ``python -m nodeil.profile {default,paper}``."""

import shutil
import sys
from pathlib import Path

from nodeil.registries import load_checked

profiles = sorted(p.stem for p in Path("profiles").glob("*.yaml"))
if len(sys.argv) != 2 or sys.argv[1] not in profiles:
    raise SystemExit(f"usage: python -m nodeil.profile NAME; NAME one of: {', '.join(profiles)}")
src = Path("profiles") / f"{sys.argv[1]}.yaml"
load_checked(src)  # validate before touching params.yaml
shutil.copyfile(src, "params.yaml")
print(f"params.yaml <- {src}")
