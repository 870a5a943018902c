from . import _threads  # noqa: F401  first: one BLAS/OpenMP thread before numpy loads
# The Python API (README "Python API and your own controller"): run a scenario, read a bag, write
# your own controller. Names are imported on first use, so `import drive_ros` stays cheap.
_API = {
    "run": "drive_ros.api", "load_bag": "drive_ros.api", "Result": "drive_ros.api",
    "ScenarioError": "drive_ros.core.scenario",
    "Controller": "drive_ros.core.control.contract", "Setup": "drive_ros.core.control.contract",
    "Period": "drive_ros.core.control.contract", "Signal": "drive_ros.core.control.contract",
    "ControllerError": "drive_ros.core.control.contract",
}
__all__ = list(_API)


def __getattr__(name: str):
    if name not in _API:
        raise AttributeError(f"module 'drive_ros' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(_API[name]), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + __all__)
