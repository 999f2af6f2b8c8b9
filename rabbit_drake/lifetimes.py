"""Freeing a diagram of Python systems: callbacks that hold their system weakly (`weak`), and a
finished diagram taken apart (`release`, `bind_release`).

pydrake frees neither a Diagram that holds systems of Python classes nor those systems: each
closed loop of this package stayed for good (1.7 MB a run_scenario, benchmarks/memory_growth.py).
They are kept by references that Python's garbage collector cannot see (measured on drake 1.51.1
and 1.58.0, tests/test_lifetimes.py):

- what a system keeps of itself: the CacheEntry that DeclareCacheEntry returns keeps its system
  alive from C++ (pybind11 keep_alive; 1.51.1 and 1.58), and on 1.51.1 so do its ports;
- on 1.51.1, DiagramBuilder.AddSystem's "ref cycle peers" (a set on the system holding its builder,
  whose set holds the diagram) together with the diagram's own reference to the Python system: a
  Python system without ports or callbacks keeps its whole diagram (1.58 frees that one);
- the callbacks Drake keeps in C++: one that refers to its system (a bound method, a lambda using
  ``self``) closes the cycle Python system -> C++ system -> callback -> Python system. Measured:
  output ports (vector ones on 1.51.1; abstract ones, allocate and calc, on both) and cache
  entries' ValueProducer (both). Event handlers, and witness functions kept in the system's
  attributes, hold nothing once `release` has run (drake issues #22515, #23930, #24162).

`weak(callback)` is the callback to hand to Drake for ports and cache entries: it reaches its
system through a weak reference (the diagram keeps its systems alive while it lives).
`release(diagram)` drops what the systems keep of themselves, once the diagram is done with, and
`bind_release(owner, diagram)` does it when `owner` (a ClosedLoop) is freed. Both are needed:
without `weak` a released diagram's systems still keep themselves through their callbacks, and
without `release` the diagram is kept by its systems.
"""

from __future__ import annotations

import types
import weakref

from pydrake.systems.framework import Diagram, System


def weak(callback):
    """`callback` (a bound method of a System, or a function whose closure holds Systems) as a function
    that calls it with those Systems reached through weak references, for Drake to keep.

    A bound method becomes a function calling the method's function on the weakly referenced
    system; a closure gets a weak proxy in place of each System of a Python class it holds (its
    other variables stay the very cells it shares with the code that made it): there, use the
    system's attributes and methods, and give Drake the system itself only through a method
    (pybind11 takes no proxy). A function without such Systems is returned as it is.
    """
    if isinstance(callback, types.MethodType) and isinstance(callback.__self__, System):
        function, system = callback.__func__, weakref.ref(callback.__self__)

        def call(*args):
            return function(system(), *args)

        call.__name__ = call.__qualname__ = f"weak {function.__qualname__}"
        return call
    if isinstance(callback, types.FunctionType):
        cells = callback.__closure__ or ()
        if not any(_holds_system(cell) for cell in cells):
            return callback
        closure = tuple(
            types.CellType(weakref.proxy(cell.cell_contents)) if _holds_system(cell) else cell
            for cell in cells
        )
        out = types.FunctionType(
            callback.__code__, callback.__globals__, callback.__name__, callback.__defaults__, closure
        )
        out.__kwdefaults__ = callback.__kwdefaults__
        return out
    if callable(callback):
        return callback
    raise TypeError(f"weak takes a callable, got {type(callback).__name__}")


def _holds_system(cell) -> bool:
    """Whether `cell` holds a System of a Python class (a Drake system, a MultibodyPlant say, makes no
    cycle with a callback that holds it)."""
    try:
        value = cell.cell_contents
    except ValueError:  # an empty cell (a variable not yet bound where the closure was made)
        return False
    return isinstance(value, System) and _is_python(value)


def release(diagram: System) -> None:
    """Take `diagram` apart so that Drake and Python can free it: the diagram and every system in it
    (in its subdiagrams too) lose their attributes (`__dict__`), and with them the ports, cache
    entries and witness functions a system keeps of itself and the builder's ref cycle peers (see
    the module docstring; the callbacks of ports and cache entries are for `weak`). A leaf system
    simulated on its own is taken apart alike.

    Call it once the diagram, its systems and its Contexts will not be used again: the systems of
    Python classes are unusable after it.
    """
    systems, stack = [diagram], [diagram] if isinstance(diagram, Diagram) else []
    while stack:
        for sub in stack.pop().GetSystems():
            systems.append(sub)
            if isinstance(sub, Diagram):
                stack.append(sub)
    for system in systems:
        if hasattr(system, "__dict__"):
            vars(system).clear()


def bind_release(owner, diagram: Diagram):
    """`release(diagram)` as soon as `owner` (what hands the diagram out, a ClosedLoop) is freed (not at
    the interpreter's exit). Returns the finalizer (`weakref.finalize`)."""
    finalizer = weakref.finalize(owner, release, diagram)
    finalizer.atexit = False
    return finalizer


def _is_python(system) -> bool:
    """Whether `system` is of a class defined in Python (not one of pydrake's own)."""
    return not type(system).__module__.startswith("pydrake.") and hasattr(system, "__dict__")


__all__ = ["bind_release", "release", "weak"]
