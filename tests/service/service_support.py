"""The helpers of tests/service/conftest.py under a unique module name.

Test modules import helpers from here, not ``from conftest import ...``: with tests/web on sys.path too,
the name ``conftest`` is ambiguous (a spawned worker process once resolved it to tests/web/conftest.py).
"""

import importlib.util
import sys
from pathlib import Path

_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)  # conftest's own sibling imports (toy_runner, ...)

_NAME = "ersim_service_conftest"
if _NAME in sys.modules:
    _module = sys.modules[_NAME]
else:
    _spec = importlib.util.spec_from_file_location(_NAME, Path(__file__).with_name("conftest.py"))
    _module = importlib.util.module_from_spec(_spec)
    sys.modules[_NAME] = _module
    _spec.loader.exec_module(_module)

assert_same_as_uninterrupted = _module.assert_same_as_uninterrupted
expire_leases = _module.expire_leases
free_port = _module.free_port
service_env = _module.service_env
run_log = _module.run_log
result_file = _module.result_file
fill_disk = _module.fill_disk
ServerProcess = _module.ServerProcess
start_worker = _module.start_worker
wait_for = _module.wait_for
