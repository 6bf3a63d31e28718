"""rlcore's environments registered with Gymnasium, and making envs from ids given as data.

Importing :mod:`rlcore.envs` registers rlcore's own envs under the ``rlcore/`` namespace.
Env ids that arrive as data (a saved file, an experiment file, the command line) are made
by :func:`make_registered`: only ids already in Gymnasium's registry, never
``"module:Id"`` (which would import the module), with keyword arguments checked against the
env's own signature before anything is built.

>>> env = make_registered("FrozenLake-v1", {"is_slippery": False})
>>> env.unwrapped.spec.kwargs["is_slippery"]
False
>>> try:
...     make_registered("FrozenLake-v1", {"is_slippery": "maybe"})
... except ValueError as error:
...     print(error)
FrozenLake-v1: is_slippery must be a bool; got 'maybe'
"""

from __future__ import annotations

import difflib
import inspect
import re
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import gymnasium as gym

from rlcore.validation import check_integer

if TYPE_CHECKING:
    from rlcore.saving import SavedFile

__all__ = [
    "ENVIRONMENTS",
    "check_env_kwargs",
    "env_for_file",
    "make_registered",
    "make_registered_vector",
    "register_envs",
    "registered_spec",
    "seed_env_factory",
]

#: (id, entry point, default kwargs): one row per environment.
ENVIRONMENTS: tuple[tuple[str, str, dict[str, object]], ...] = (
    ("rlcore/Hallway-v0", "rlcore.envs.hallway:HallwayEnv", {}),
    ("rlcore/Chain-v0", "rlcore.envs.generators:ChainEnv", {}),
    ("rlcore/RandomMDP-v0", "rlcore.envs.generators:RandomMDPEnv", {}),
    ("rlcore/GridWorld-v0", "rlcore.envs.grid_world:GridWorldEnv", {}),
)

#: Keyword arguments of ``gymnasium.make`` itself (not of the env) that data may set.
MAKE_KWARGS = ("max_episode_steps",)

_TYPES: dict[str, tuple[type, ...]] = {
    "bool": (bool,),
    "int": (int,),
    "float": (int, float),
    "str": (str,),
    "None": (type(None),),
    "list": (list, tuple),
    "tuple": (list, tuple),
    "dict": (dict,),
}


def register_envs() -> None:
    """Register every row of :data:`ENVIRONMENTS` (idempotent)."""
    for env_id, entry_point, kwargs in ENVIRONMENTS:
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, kwargs=dict(kwargs))


def registered_spec(env_id: Any) -> gym.envs.registration.EnvSpec:
    """The registry entry of ``env_id``; a ValueError for any id Gymnasium has not registered.

    ``"module:Id"`` is refused: Gymnasium would import ``module`` to find the id, and an id
    that arrives as data must never import anything.
    """
    if not isinstance(env_id, str) or not env_id:
        raise ValueError(f"an env id must be a non-empty string; got {env_id!r}")
    if ":" in env_id:
        raise ValueError(
            f"env id {env_id!r} names a module to import ('module:id'); rlcore makes only ids "
            "already registered with Gymnasium (import the module in your own code first)"
        )
    spec = gym.registry.get(env_id)
    if spec is None:
        close = difflib.get_close_matches(env_id, list(gym.registry), n=3, cutoff=0.7)
        hint = f"; did you mean {' or '.join(map(repr, close))}?" if close else ""
        raise ValueError(f"unknown env id {env_id!r}: Gymnasium has not registered it{hint}")
    return spec


def _accepted_types(annotation: Any, default: Any) -> tuple[type, ...] | None:
    """The JSON-ish types an argument takes, from its annotation or default; None if unknown."""
    if isinstance(annotation, str) and annotation:
        names = re.findall(r"[A-Za-z_][A-Za-z_0-9.]*", re.sub(r"\[.*?\]", "", annotation))
        if names and all(name in _TYPES for name in names):
            return tuple(t for name in names for t in _TYPES[name])
    if isinstance(default, bool):
        return (bool,)
    if isinstance(default, (int, float)):
        return (int, float)
    if isinstance(default, str):
        return (str,)
    return None


def _matches(value: Any, types: tuple[type, ...]) -> bool:
    if isinstance(value, bool):
        return bool in types
    return isinstance(value, types)


def _parameters(spec: gym.envs.registration.EnvSpec) -> Mapping[str, inspect.Parameter] | None:
    entry = spec.entry_point
    try:
        creator: Any = (
            gym.envs.registration.load_env_creator(entry) if isinstance(entry, str) else entry
        )
    except Exception as error:  # a registered env whose own module or dependency is missing
        raise ValueError(
            f"{spec.id} is registered but cannot be loaded: {type(error).__name__}: "
            f"{str(error).splitlines()[0] if str(error) else ''}"
        ) from None
    try:
        return inspect.signature(creator).parameters
    except (TypeError, ValueError):
        return None


def check_env_kwargs(env_id: str, kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """``kwargs`` checked against the registered env's signature, or a ValueError naming one.

    Unknown names are refused (unless the env takes ``**kwargs``), and a value whose type the
    env's annotation or default rules out (``is_slippery="maybe"``) is refused.
    """
    spec = registered_spec(env_id)
    if not isinstance(kwargs, Mapping):
        raise ValueError(f"{env_id}: keyword arguments must be a table; got {kwargs!r}")
    parameters = _parameters(spec)
    checked: dict[str, Any] = {}
    for name, value in kwargs.items():
        if name == "max_episode_steps":
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{env_id}: max_episode_steps must be an int >= 1; got {value!r}")
            checked[name] = value
            continue
        if parameters is None:
            checked[name] = value
            continue
        parameter = parameters.get(name)
        if parameter is None or parameter.kind is inspect.Parameter.POSITIONAL_ONLY:
            if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values()):
                checked[name] = value
                continue
            known = [p for p, v in parameters.items() if v.kind is not v.VAR_POSITIONAL]
            raise ValueError(
                f"{env_id} takes no keyword argument {name!r} "
                f"(it takes: {', '.join([*known, *MAKE_KWARGS])})"
            )
        default = spec.kwargs.get(name, parameter.default)
        types = _accepted_types(parameter.annotation, default)
        if types is not None and not _matches(value, types):
            wanted = " or ".join(sorted({"None" if t is type(None) else t.__name__ for t in types}))
            raise ValueError(f"{env_id}: {name} must be a {wanted}; got {value!r}")
        checked[name] = value
    return checked


def make_registered(env_id: str, kwargs: Mapping[str, Any] | None = None) -> gym.Env[Any, Any]:
    """``gymnasium.make`` of a registered id with checked kwargs; a ValueError naming the problem.

    Any error the env raises while being built (``map_name="9x9"``: a KeyError inside
    FrozenLake) becomes a ValueError naming the id and the keyword arguments.
    """
    spec = registered_spec(env_id)
    checked = check_env_kwargs(env_id, kwargs or {})
    try:
        return gym.make(spec, **checked)
    except Exception as error:  # any failure of the env's own constructor
        given = ", ".join(f"{k}={v!r}" for k, v in checked.items()) or "no keyword arguments"
        detail = str(error).splitlines()[0] if str(error) else ""
        raise ValueError(
            f"{env_id} could not be made with {given}: {type(error).__name__}"
            f"{': ' + detail if detail else ''}"
        ) from None


def seed_env_factory(make_env: Any, num_envs: int | None = None) -> Callable[[], Any]:
    """What makes each seed's env in a batch of seeds (``BatchedDQN``, ``BatchedReinforce``).

    An env id gives ``gymnasium.make(id)``, or with ``num_envs=n`` the vector env
    :func:`make_registered_vector` ``(id, n)``; a function is called as it is (``num_envs``
    is refused with it: it makes its own envs).
    """
    if isinstance(make_env, str):
        if num_envs is None:
            return lambda: gym.make(make_env)
        count = check_integer(num_envs, "num_envs", minimum=1)
        return lambda: make_registered_vector(make_env, count)
    if num_envs is not None:
        raise ValueError(
            f"num_envs={num_envs!r} goes with an env id; a make_env function returns "
            "the vector env itself"
        )
    if not callable(make_env):
        raise ValueError(f"make_env must be an env id or a function; got {make_env!r}")
    return make_env


def make_registered_vector(
    env_id: str, num_envs: int, kwargs: Mapping[str, Any] | None = None
) -> gym.vector.VectorEnv[Any, Any, Any]:
    """``num_envs`` sub-envs :func:`make_registered` would make, as one SyncVectorEnv.

    The vector env of ``num_envs`` in an experiment file, ``rlcore train --num-envs`` and
    ``BatchedDQN(id, seeds, num_envs=n)``: each sub-env is ``gymnasium.make(env_id,
    **kwargs)``, and an ended sub-env is reset within the step that ended it (autoreset mode
    SAME_STEP), so every sub-env makes a transition at every vector step (what lets seeds on
    such envs step as one batch; :mod:`rlcore.deep.batched_envs`).

    >>> env = make_registered_vector("CartPole-v1", 3)
    >>> env.num_envs, env.metadata["autoreset_mode"].value
    (3, 'SameStep')
    """
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise ValueError(f"num_envs must be an integer >= 1; got {num_envs!r}")
    make_registered(env_id, kwargs).close()  # the id and kwargs checked, one env built
    checked = check_env_kwargs(env_id, kwargs or {})
    return gym.make_vec(
        registered_spec(env_id), num_envs, vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}, **checked,
    )  # fmt: skip


def env_for_file(saved: SavedFile, env: gym.Env[Any, Any] | None) -> gym.Env[Any, Any]:
    """The env to load ``saved`` into: ``env`` checked against the file, or the file's env made.

    The file's env is made only from an id already in Gymnasium's registry and its JSON
    keyword arguments (:func:`make_registered`); anything else raises
    :class:`rlcore.saving.FileFormatError` asking for ``env=``.
    """
    if env is not None:
        if not isinstance(env, gym.Env):
            raise ValueError(f"env must be a gymnasium.Env; got {env!r}")
        saved.check_spaces(env)
        return env
    description = saved.env
    if description is None:
        raise saved.error("it was saved with an env that has no registered id; pass env=")
    if description["kwargs"] is None:
        raise saved.error(
            f"its env {description['id']} was made with keyword arguments that a file cannot "
            "hold; pass env="
        )
    kwargs = dict(description["kwargs"])
    if description["max_episode_steps"] is not None:
        kwargs["max_episode_steps"] = description["max_episode_steps"]
    try:
        made = make_registered(description["id"], kwargs)
    except ValueError as error:
        raise saved.error(f"its env cannot be made: {error}; pass env=") from None
    saved.check_spaces(made)
    return made
