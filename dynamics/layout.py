"""Named slices of a flat vector: decision variables, parameters and kernel inputs by name.

CasADi's solvers and compiled kernels take flat vectors; a `VariableLayout` is the one
object that says where each named part sits in such a vector (in the spirit of opty's
``Problem.fill_free`` / ``extract_values``), so that the code building a symbolic
function and the code filling its numeric input read the same positions:

>>> lay = VariableLayout.of(("force_N", ()), ("point_m", 2), ("select", (2, 3)))
>>> lay.size, lay["force_N"], lay["point_m"]
(9, 0, slice(1, 3, None))
>>> v = lay.pack(force_N=5.0, point_m=[0.06, 0.04], select=np.eye(2, 3))
>>> lay.unpack(v)["point_m"]
array([0.06, 0.04])

A field is a scalar (shape ``()``; its index is an int), a vector (``n`` or ``(n,)``,
optionally with one name per element: a sequence of strings) or a matrix (``(r, c)``,
stored column-major as CasADi does).  `pack`/`unpack` index the first axis, so a batch
of vectors is ``(size, B)``; `join`/`unpack` also build and split CasADi expressions.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

Shape = tuple[int, ...]


def _field_spec(spec: Any) -> tuple[Shape, tuple[str, ...]]:
    """``()`` / ``n`` / ``(n,)`` / ``(r, c)`` / element names -> (shape, element names)."""
    if isinstance(spec, int | np.integer):
        return (int(spec),), ()
    spec = tuple(spec)
    if spec and all(isinstance(s, str) for s in spec):
        return (len(spec),), tuple(spec)
    if len(spec) > 2 or not all(isinstance(s, int | np.integer) and s >= 0 for s in spec):
        raise ValueError(f"a field is (), n, (n,), (r, c) or element names; got {spec!r}")
    return tuple(int(s) for s in spec), ()


@dataclass(frozen=True)
class VariableLayout:
    """Names to positions in a flat vector (see the module docstring).

    ``fields``: ``(name, spec)`` pairs in vector order; build with `of` or `scalars`.
    """

    fields: tuple[tuple[str, Shape], ...]
    element_names: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    _slots: dict[str, int | slice] = field(init=False, repr=False, compare=False)
    _elements: dict[str, int] = field(init=False, repr=False, compare=False)
    _scalar_only: bool = field(init=False, repr=False, compare=False)
    size: int = field(init=False)

    @classmethod
    def of(cls, *fields: tuple[str, Any]) -> VariableLayout:
        """A layout from ``(name, spec)`` pairs (spec: ``()``, ``n``, ``(r, c)`` or element names)."""
        shapes, labels = [], {}
        for name, spec in fields:
            shape, names = _field_spec(spec)
            shapes.append((name, shape))
            if names:
                labels[name] = names
        return cls(tuple(shapes), labels)

    @classmethod
    def scalars(cls, *names: str) -> VariableLayout:
        """A layout of scalar fields only."""
        return cls.of(*((n, ()) for n in names))

    def __post_init__(self) -> None:
        slots: dict[str, int | slice] = {}
        elements: dict[str, int] = {}
        k = 0
        for name, shape in self.fields:
            if name in slots:
                raise ValueError(f"field {name!r} appears twice")
            n = int(np.prod(shape)) if shape else 1
            slots[name] = k if shape == () else slice(k, k + n)
            if shape == ():
                elements[name] = k
            for j, label in enumerate(self.element_names.get(name, ())):
                if label in elements:
                    raise ValueError(f"element name {label!r} appears twice")
                elements[label] = k + j
            k += n
        object.__setattr__(self, "_slots", slots)
        object.__setattr__(self, "_elements", elements)
        object.__setattr__(self, "size", k)
        object.__setattr__(self, "_scalar_only", all(shape == () for _, shape in self.fields))

    # ------------------------------------------------------------------ positions
    @property
    def names(self) -> tuple[str, ...]:
        """The fields, in vector order."""
        return tuple(n for n, _ in self.fields)

    def __getitem__(self, name: str) -> int | slice:
        """The position of a field: an int for a scalar, else a slice."""
        return self._slots[name]

    def __contains__(self, name: object) -> bool:
        return name in self._slots

    def shape(self, name: str) -> Shape:
        return dict(self.fields)[name]

    def index(self, name: str) -> int:
        """The position of a scalar field or of a named element of a vector field."""
        return self._elements[name]

    def labels(self) -> tuple[str, ...]:
        """One name per element: the element names where given, else ``field[i]`` (scalars: the field)."""
        out: list[str] = []
        for name, shape in self.fields:
            if shape == ():
                out.append(name)
            elif name in self.element_names:
                out.extend(self.element_names[name])
            else:
                out.extend(f"{name}[{i}]" for i in range(int(np.prod(shape))))
        return tuple(out)

    # ------------------------------------------------------------------ values
    def pack(self, **values: Any) -> np.ndarray:
        """The flat vector (size,) of every field's value, or (size, B) when values carry a batch axis
        after their own shape (scalars broadcast); matrices are stored column-major."""
        if values.keys() != self._slots.keys():
            missing = [n for n in self.names if n not in values]
            unknown = [n for n in values if n not in self._slots]
            raise KeyError(f"pack: missing fields {missing}, unknown fields {unknown}")
        flat = self._pack_flat(values)
        if flat is not None:
            return flat
        parts, batch = [], ()
        k = 0
        for name, shape in self.fields:
            v = np.asarray(values[name], float)
            if len(shape) == 2:
                if v.shape != shape:
                    raise ValueError(f"pack: {name} must have shape {shape}, got {v.shape}")
                v, own = v.ravel(order="F"), 1
            else:
                own = len(shape)
                if v.shape[:own] != shape:
                    raise ValueError(f"pack: {name} must have shape {shape}, got {v.shape}")
            n = int(np.prod(shape)) if shape else 1
            parts.append((slice(k, k + n), v.reshape(n, *v.shape[own:])))
            batch = np.broadcast_shapes(batch, v.shape[own:])
            k += n
        out = np.empty((self.size, *batch))
        for sl, v in parts:
            v = v.reshape(v.shape[0], *([1] * (len(batch) + 1 - v.ndim)), *v.shape[1:])
            out[sl] = np.broadcast_to(v, (sl.stop - sl.start, *batch))
        return out

    def _pack_flat(self, values: Mapping[str, Any]) -> np.ndarray | None:
        """`pack` without a batch axis (every value of its field's own shape), or None (the cheap
        path of the solvers' per-call vectors)."""
        if self._scalar_only:
            out = np.array([values[n] for n in self._slots], float)
            return out if out.shape == (self.size,) else None
        parts = []
        for name, shape in self.fields:
            v = np.asarray(values[name], float)
            if v.shape != shape:
                return None
            parts.append(v.ravel(order="F"))
        return np.concatenate(parts) if parts else np.zeros(0)

    def unpack(self, v: Any) -> dict[str, Any]:
        """Every field of the vector ``v`` (numpy: first axis; CasADi: a column), matrices reshaped."""
        out = {}
        symbolic = isinstance(v, ca.MX | ca.SX | ca.DM)
        for name, shape in self.fields:
            part = v[self._slots[name]]
            if len(shape) == 2:
                part = ca.reshape(part, *shape) if symbolic else np.reshape(part, shape, order="F")
            out[name] = part
        return out

    def join(self, **parts: Any) -> Any:
        """The CasADi column of the fields' expressions in vector order (matrices column-major)."""
        missing = [n for n in self.names if n not in parts]
        if missing or len(parts) != len(self.fields):
            raise KeyError(f"join: missing fields {missing}, given {sorted(parts)}")
        return ca.vertcat(*(ca.vec(parts[n]) if len(s) == 2 else parts[n] for n, s in self.fields))

    def symbol(self, name: str, kind: type = ca.MX) -> Any:
        """A CasADi symbol (``kind``: ``ca.MX`` or ``ca.SX``) of the whole vector."""
        return kind.sym(name, self.size)
