"""The finite elements: the problem (unknowns, forms, history, crack band), the bordered
Newton solver, dissipation-controlled path following, and a strip specimen.

Imported lazily: ``from fenics_triad.fem import TriadProblem`` compiles nothing until a
problem is built."""

_EXPORTS = {"TriadProblem": "problem", "BorderedNewton": "solver",
            "DissipationPath": "pathfollow", "PathSettings": "pathfollow", "Strip": "strip"}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
