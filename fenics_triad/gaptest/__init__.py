"""The tensile gap test: the scene, the specimen's mesh, the run (controls, phases,
records), its outputs and checkpoints.

Imported lazily, so reading and checking a scene does not import dolfinx."""

_EXPORTS = {"GapTest": "specimen", "run_scene": "specimen", "check_inputs": "specimen",
            "load_scene": "scene", "gap_test_mesh": "mesh"}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
