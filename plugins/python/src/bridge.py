"""Glue between seebelow's `python` sampler plugin (Rust, plugins/python) and a user's class.

The plugin packs the grid and the history into bytes (float64, little-endian as the machine);
these functions wrap them as read-only NumPy arrays, build the user's object, and describe an
exception for the plugin's error message. docs/plugins.md, "Writing a sampler in Python".
"""

import importlib.util
import inspect
import os
import site
import sys
import traceback
import types

np = None

#: Columns of one row of `grid.cells`.
GRID_COLUMNS = 7
#: Columns of the packed history block (`cell` travels separately, as int64).
HISTORY_COLUMNS = 11


def setup(paths, site_dirs):
    """Puts `paths` and then the venvs' `site_dirs` at the front of sys.path, imports NumPy.

    Returns the interpreter's version as "X.Y" and NumPy's version."""
    global np
    before = list(sys.path)
    for d in site_dirs:
        site.addsitedir(d)  # also reads the directory's .pth files
    added = [p for p in sys.path if p not in before]
    front = [p for p in paths if p not in before and p not in added]
    sys.path[:] = front + added + [p for p in before if p not in front]
    import numpy

    np = numpy
    return numpy.__version__


def python_version():
    """The running interpreter's "X.Y" (for a venv's lib/pythonX.Y/site-packages)."""
    return f"{sys.version_info[0]}.{sys.version_info[1]}"


def import_file(path, name):
    """Imports the file `path` as the module `name` (registered in sys.modules)."""
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot import {path}: not a Python source file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module


def takes_seed(cls):
    """Whether `cls(...)` accepts a `seed` keyword (a `seed` parameter or **kwargs)."""
    try:
        params = inspect.signature(cls).parameters.values()
    except (TypeError, ValueError):
        return False
    return any(
        p.name == "seed" and p.kind != p.POSITIONAL_ONLY or p.kind == p.VAR_KEYWORD for p in params
    )


def construct(cls, kwargs, seed):
    """`cls(**kwargs, seed=seed)`, or `cls(**kwargs)` then `obj.seed = seed` when `cls` takes
    no `seed`."""
    if takes_seed(cls):
        return cls(**kwargs, seed=seed)
    obj = cls(**kwargs)
    try:
        obj.seed = seed
    except AttributeError:
        pass  # __slots__ without `seed`: the class chose not to know it
    return obj


def make_grid(cells, n, nu, nv, dx, dy, position, orientation):
    """The grid as the user's methods see it: a namespace of read-only arrays and numbers."""
    a = np.frombuffer(cells, dtype=np.float64).reshape(n, GRID_COLUMNS)
    return types.SimpleNamespace(
        cells=a,
        points=a[:, 0:3],
        normals=a[:, 3:6],
        valid=a[:, 6] != 0.0,
        nu=nu,
        nv=nv,
        dx=dx,
        dy=dy,
        frame_position=np.array(position, dtype=np.float64),
        frame_orientation=np.array(orientation, dtype=np.float64),
    )


def make_history(cells, block, n):
    """The history as a dict of arrays, one row per palpation so far."""
    c = np.frombuffer(cells, dtype=np.int64)
    b = np.frombuffer(block, dtype=np.float64).reshape(n, HISTORY_COLUMNS)
    return {
        "cell": c,
        "stiffness": b[:, 0],
        "hit": b[:, 1] != 0.0,
        "contact": b[:, 2:5],
        "deepest": b[:, 5:8],
        "max_force": b[:, 8],
        "displacement": b[:, 9],
        "duration": b[:, 10],
    }


def make_observation(cell, row):
    """One observation as a dict: numbers, and (3,) arrays for the points."""
    return {
        "cell": cell,
        "stiffness": row[0],
        "hit": row[1] != 0.0,
        "contact": np.array(row[2:5], dtype=np.float64),
        "deepest": np.array(row[5:8], dtype=np.float64),
        "max_force": row[8],
        "displacement": row[9],
        "duration": row[10],
    }


def as_float_array(obj):
    """(shape, bytes) of `obj` as a C-contiguous float64 array, or (None, why) when it is not
    a numeric array."""
    try:
        a = np.ascontiguousarray(np.asarray(obj, dtype=np.float64))
    except (TypeError, ValueError) as e:
        return None, f"{type(obj).__name__} that is not a numeric array ({e})"
    return a.shape, a.tobytes()


def describe(exc, tb, roots, limit):
    """(type, message, file, line, traceback text) of an exception and its traceback `tb` (the
    exception's own when None; PyO3 keeps it apart): `file:line` is the innermost
    frame under one of `roots` (the user's directories), else the innermost frame; the text is
    the last `limit` frames, formatted as Python prints them."""
    frames = [
        f
        for f in traceback.extract_tb(tb if tb is not None else exc.__traceback__)
        if not f.filename.startswith("<frozen") and f.filename != __file__
    ]
    kind = type(exc)
    name = kind.__qualname__
    if kind.__module__ not in ("builtins", "__main__"):
        name = f"{kind.__module__}.{name}"
    message = str(exc)
    file, line = None, None
    if isinstance(exc, SyntaxError) and exc.filename:
        file, line = exc.filename, exc.lineno
        message = exc.msg
    else:
        roots = [os.path.join(os.path.abspath(r), "") for r in roots]
        ours = [f for f in frames if any(os.path.abspath(f.filename).startswith(r) for r in roots)]
        pick = ours[-1] if ours else (frames[-1] if frames else None)
        if pick is not None:
            file, line = pick.filename, pick.lineno
    text = "".join(traceback.format_list(frames[-limit:])).rstrip()
    if isinstance(exc, SyntaxError) and exc.text:
        text = f'  File "{file}", line {line}\n    {exc.text.strip()}'
    return name, message, file, line, text
