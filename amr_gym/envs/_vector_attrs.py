"""``call``, ``get_attr`` and ``set_attr`` of the native vector env, with the semantics of
Gymnasium's ``SyncVectorEnv`` (a tuple with one value per sub-env; ``set_attr`` takes one
value for all or a list or tuple of one per sub-env).

The sub-envs are rows of arrays, not env objects. Per sub-env: ``track``, ``np_random``,
``np_random_seed`` and whatever ``set_attr`` set; any other name is an attribute of the
vector env (the scalar env's arguments, ``laps``, ``plant``...), the same for every sub-env.
``call`` of a method is refused: ``SyncVectorEnv`` calls it once per sub-env, which here
would run the whole batch's method ``num_envs`` times. ``set_attr`` of an attribute the
vector env already has is refused too: the compiled kernels read it from their tables,
built at construction.
"""

from __future__ import annotations

from typing import Any

from amr_gym.envs import _validation as check

#: The attributes that differ between sub-envs.
PER_SUB_ENV = ("track", "np_random", "np_random_seed")


class SubEnvAttributes:
    """Mixin of :class:`~amr_gym.envs.amr_track_vector.AMRTrackVectorEnv`."""

    num_envs: int
    #: "new" (before the first reset), "running" or "closed".
    _phase: str = "new"

    def _open(self, what: str) -> None:
        if self._phase == "closed":
            raise check.lifecycle_error(what, "closed", type(self).__name__)

    def _user_attrs(self) -> dict[str, tuple[Any, ...]]:
        attrs = self.__dict__.get("_set_attrs")
        if attrs is None:
            attrs = self.__dict__["_set_attrs"] = {}
        return attrs

    def _values(self, name: str) -> tuple[Any, ...]:
        if not isinstance(name, str):
            raise TypeError(f"an attribute name must be a str, got {type(name).__name__} {name!r}")
        n = self.num_envs
        if name == "track":
            return tuple(self.track_of(i) for i in range(n))  # type: ignore[attr-defined]
        if name == "np_random":
            return self.sub_env_np_random  # type: ignore[attr-defined]
        if name == "np_random_seed":
            return self.np_random_seed  # type: ignore[attr-defined]
        if name in self._user_attrs():
            return self._user_attrs()[name]
        if name.startswith("_") or not hasattr(self, name):
            raise AttributeError(
                f"{type(self).__name__} has no attribute {name!r} (per sub-env: "
                f"{', '.join(PER_SUB_ENV)} and those set by set_attr; or a public attribute "
                "of the vector env)"
            )
        return (getattr(self, name),) * n

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """Attribute ``name`` of every sub-env (module docstring)."""
        self._open("get_attr")
        return self._values(name)

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """As ``SyncVectorEnv.call`` for attributes (each sub-env's value); a method is
        refused (module docstring).
        """
        self._open("call")
        values = self._values(name)
        if any(callable(v) for v in values):
            raise AttributeError(
                f"{type(self).__name__}.call({name!r}): the sub-envs are rows of arrays, not "
                "env objects, so they have no methods to call one by one; call the vector "
                "env's method directly, or use vectorization_mode='sync' for the scalar "
                "envs' methods"
            )
        if args or kwargs:
            raise TypeError(f"call({name!r}) of an attribute takes no arguments")
        return values

    def set_attr(self, name: str, values: Any) -> None:
        """Set ``name`` on every sub-env: ``values`` one value for all, or a list or tuple
        of one per sub-env (``SyncVectorEnv.set_attr``). Only names the vector env does
        not have already (module docstring).
        """
        self._open("set_attr")
        if not isinstance(name, str) or not name.isidentifier() or name.startswith("_"):
            raise ValueError(f"set_attr needs a public attribute name, got {name!r}")
        if name in PER_SUB_ENV or (name not in self._user_attrs() and hasattr(self, name)):
            raise AttributeError(
                f"cannot set {name!r} on the sub-envs of {type(self).__name__}: the compiled "
                "kernels read it from tables built at construction; make a new env with it "
                "(set_attr takes new attributes only)"
            )
        if not isinstance(values, (list, tuple)):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(
                "Values must be a list or tuple with length equal to the number of "
                f"environments. Got `{len(values)}` values for {self.num_envs} environments."
            )
        self._user_attrs()[name] = tuple(values)
