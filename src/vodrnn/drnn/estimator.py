"""The scikit-learn parameter protocol of the correctors: ``get_params(deep)`` and ``set_params``.

A corrector's ``__init__`` takes its hyper-parameters by keyword and stores each under its own
name, normalised (sequences as tuples of numbers; a value already in that form is stored as the
very object given); :meth:`HyperParameters.get_params` (each class's own, JSON-serialisable)
returns exactly what is stored, so that ``type(c)(**c.get_params())`` is an unfitted copy and
``sklearn.base.clone``, which checks that ``__init__`` keeps each argument it is given, works.
"""

from __future__ import annotations

from typing import Any


class HyperParameters:
    """Mixin: ``set_params`` through ``__init__`` (so a bad value is refused as there)."""

    def get_params(self, deep: bool = True) -> dict[str, Any]:  # each corrector defines its own
        """Hyper-parameters as ``__init__`` stores them, JSON-serialisable (each class defines it)."""
        raise NotImplementedError

    def set_params(self, **params: Any) -> "HyperParameters":
        """Change hyper-parameters; unknown names are a ValueError, values are checked by ``__init__``."""
        current = self.get_params()
        unknown = sorted(set(params) - set(current))
        if unknown:
            raise ValueError(f"{type(self).__name__} has no parameter(s) {', '.join(unknown)}; "
                             f"it has {', '.join(current)}")
        fresh = type(self)(**{**current, **params})
        for key in params:
            setattr(self, key, getattr(fresh, key))
        return self
