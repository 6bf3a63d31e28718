"""Saved files as an attacker and a careless user would hand them to rlcore.

For every learner family: crafted files (an env id with a module prefix, an entry point
beside the env, sizes far beyond the file's own data, each kind of corruption) are loaded in
a fresh process whose working folder holds a module that leaves a marker file when imported;
the marker must never appear and every load must fail with FileFormatError naming the file.
A hypothesis test mutates saved files and checks that loading gives back an equal learner or
that one error, never anything else.
"""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from safetensors.numpy import load as load_arrays
from safetensors.numpy import save as save_arrays

from rlcore.saving import FileFormatError, _checksum, load_file

HAS_TORCH = importlib.util.find_spec("torch") is not None


# -- one small saved file per learner family ---------------------------------------------
def _tabular(path: Path) -> None:
    from rlcore.tabular import QLearning

    QLearning(gym.make("FrozenLake-v1"), seed=1).learn(150).save(path)


def _model_based(path: Path) -> None:
    from rlcore.model_based import ModelBasedAgent

    ModelBasedAgent(gym.make("FrozenLake-v1"), seed=1).learn(60).save(path)


def _dyna(path: Path) -> None:
    from rlcore.model_based import DynaQ

    DynaQ(gym.make("FrozenLake-v1"), planning_steps=2, seed=1).learn(60).save(path)


def _sweeping(path: Path) -> None:
    from rlcore.model_based import PrioritizedSweeping

    PrioritizedSweeping(gym.make("FrozenLake-v1"), planning_steps=2, seed=1).learn(60).save(path)


def _dqn(path: Path) -> None:
    from rlcore.deep import DQN

    DQN(gym.make("CartPole-v1"), learning_starts=20, train_freq=10, gradient_steps=2,
        buffer_size=500, net_arch=(8,), seed=1).learn(60).save(path)


def _fitted_q(path: Path) -> None:
    from rlcore.deep import FittedQ
    from rlcore.deep.regressors import MLPRegressor

    regressor = MLPRegressor(hidden=(8,), min_steps=5, seed=0)
    FittedQ(gym.make("CartPole-v1"), points_per_iteration=20, regressor=regressor,
            seed=1).learn(40).save(path)


def _finite_difference(path: Path) -> None:
    from rlcore.policy_search import FiniteDifference

    FiniteDifference(gym.make("CartPole-v1"), "linear_softmax", seed=1).learn(episodes=3).save(
        path
    )


def _reinforce(path: Path) -> None:
    from rlcore.policy_search import Reinforce

    Reinforce(gym.make("CartPole-v1"), "mlp_softmax", seed=1).learn(episodes=2).save(path)


def _bandit(path: Path) -> None:
    from rlcore.bandits import UCB1, run_bandit
    from rlcore.envs import BernoulliBandit

    agent = UCB1(3, seed=1)
    run_bandit(BernoulliBandit([0.2, 0.5, 0.8]), agent, 50)
    agent.save(path)


def _linucb(path: Path) -> None:
    from rlcore.bandits import LinUCB

    agent = LinUCB(3, 2, seed=1)
    agent.update(1, 1.0, np.array([0.5, -1.0]))
    agent.save(path)


#: family -> (writer, "module:Class" that loads it, torch needed)
FAMILIES: dict[str, tuple[Callable[[Path], None], str, bool]] = {
    "tabular": (_tabular, "rlcore.tabular:QLearning", False),
    "model-based": (_model_based, "rlcore.model_based:ModelBasedAgent", False),
    "dyna-q": (_dyna, "rlcore.model_based:DynaQ", False),
    "prioritized-sweeping": (_sweeping, "rlcore.model_based:PrioritizedSweeping", False),
    "dqn": (_dqn, "rlcore.deep:DQN", True),
    "fitted-q": (_fitted_q, "rlcore.deep:FittedQ", True),
    "finite-difference": (_finite_difference, "rlcore.policy_search:FiniteDifference", False),
    "reinforce": (_reinforce, "rlcore.policy_search:Reinforce", True),
    "ucb1": (_bandit, "rlcore.bandits:UCB1", False),
    "linucb": (_linucb, "rlcore.bandits:LinUCB", False),
}
AVAILABLE = [name for name, (_, _, torch) in FAMILIES.items() if HAS_TORCH or not torch]
HAS_ENV = {"tabular", "model-based", "dyna-q", "prioritized-sweeping", "dqn", "fitted-q",
           "finite-difference", "reinforce"}


def _loader(family: str) -> Any:
    module, _, name = FAMILIES[family][1].partition(":")
    return getattr(importlib.import_module(module), name)


@pytest.fixture(scope="module")
def originals(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("originals")
    paths = {}
    for family in AVAILABLE:
        paths[family] = folder / f"{family}.safetensors"
        FAMILIES[family][0](paths[family])
    return paths


# -- crafting files (valid checksums, so only the trust rules stand in the way) ----------
def _parts(path: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    data = path.read_bytes()
    header = json.loads(data[8 : 8 + int.from_bytes(data[:8], "little")])
    return json.loads(header["__metadata__"]["rlcore"]), load_arrays(data)


def craft(
    source: Path,
    target: Path,
    document: Callable[[dict[str, Any]], None] | None = None,
    arrays: Callable[[dict[str, np.ndarray]], None] | None = None,
) -> Path:
    """A copy of ``source`` with its JSON and arrays edited, re-signed with a valid checksum."""
    body, tensors = _parts(source)
    if document is not None:
        document(body)
    if arrays is not None:
        arrays(tensors)
    text = json.dumps(body)
    target.write_bytes(
        save_arrays(tensors, metadata={"rlcore": text, "rlcore.sha256": _checksum(text, tensors)})
    )
    return target


def _set(*keys: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def edit(body: dict[str, Any]) -> None:
        node = body
        for key in keys[:-1]:
            node = node[key]
        node[keys[-1]] = value

    return edit


EVIL_ENVS = {
    "module-prefix": {"id": "evilmod:Evil-v0", "kwargs": {}, "max_episode_steps": None},
    "entry-point": {"id": "FrozenLake-v1", "kwargs": {}, "max_episode_steps": None,
                    "entry_point": "evilmod:Evil"},
    "unregistered": {"id": "Evil-v0", "kwargs": {}, "max_episode_steps": None},
    "kwarg-entry-point": {"id": "FrozenLake-v1", "kwargs": {"entry_point": "evilmod:Evil"},
                          "max_episode_steps": None},
}

#: family -> edits that ask for far more memory than the file holds
HUGE: dict[str, list[Callable[[dict[str, Any]], None]]] = {
    "tabular": [_set("state", "stream", "block", value=10**12)],
    "model-based": [],
    "dqn": [_set("config", "buffer_size", value=10**10),
            _set("config", "net_arch", value=[10**5, 10**5])],
    "fitted-q": [_set("state", "regressor", "settings", "hidden", value=[10**6])],
    "reinforce": [_set("state", "policy", "config", "hidden_sizes", value=[10**6])],
    "finite-difference": [_set("state", "policy", "config", "observation_size", value=10**9)],
    "ucb1": [_set("config", "num_arms", value=10**12)],
    "linucb": [_set("config", "dimension", value=10**6)],
}


def _corruptions(original: Path, folder: Path, family: str) -> dict[str, Path]:
    """Every bad file of ``family``, by name."""
    data = original.read_bytes()
    files: dict[str, Path] = {}

    def write(name: str, content: bytes) -> None:
        files[name] = folder / f"{family}--{name}.safetensors"
        files[name].write_bytes(content)

    write("empty", b"")
    write("truncated-header", data[:20])
    write("truncated-data", data[: len(data) - 7])
    flipped = bytearray(data)
    flipped[len(data) - 3] ^= 0x40
    write("flipped-data", bytes(flipped))
    header_flip = bytearray(data)
    header_flip[12] ^= 0x01
    write("flipped-header", bytes(header_flip))
    write("not-safetensors", b"\x00" * 64)
    files["json-list"] = craft(original, folder / f"{family}--json-list.safetensors")
    body, tensors = _parts(original)
    listed = json.dumps([body])
    files["json-list"].write_bytes(save_arrays(
        tensors, metadata={"rlcore": listed, "rlcore.sha256": _checksum(listed, tensors)}))
    files["missing-entry"] = craft(original, folder / f"{family}--missing.safetensors",
                                   document=lambda b: b.pop("state"))
    if body["state"]:
        files["missing-state-key"] = craft(original, folder / f"{family}--no-key.safetensors",
                                           document=lambda b: b["state"].clear())
    files["missing-array"] = craft(original, folder / f"{family}--no-array.safetensors",
                                   arrays=lambda a: a.pop(sorted(a)[0]))
    files["other-learner"] = craft(original, folder / f"{family}--other.safetensors",
                                   document=_set("class", value="SomethingElse"))
    if family in HAS_ENV:
        for name, env in EVIL_ENVS.items():
            files[f"env-{name}"] = craft(original, folder / f"{family}--{name}.safetensors",
                                         document=_set("env", value=env))
    for index, edit in enumerate(HUGE.get(family, [])):
        files[f"huge-{index}"] = craft(original, folder / f"{family}--huge{index}.safetensors",
                                       document=edit)
    return files


LOAD_ALL = textwrap.dedent(
    """
    import importlib, json, sys
    from rlcore.saving import FileFormatError
    results = {}
    for name, (loader, path) in json.loads(sys.argv[1]).items():
        module, _, cls = loader.partition(":")
        try:
            getattr(importlib.import_module(module), cls).load(path)
            results[name] = ["loaded", ""]
        except FileFormatError as error:
            results[name] = ["FileFormatError", str(error)]
        except BaseException as error:  # anything else is a defect the test reports
            results[name] = [type(error).__name__, str(error)[:300]]
    print(json.dumps(results))
    """
)


def test_crafted_and_corrupt_files_never_run_code_and_raise_one_error(
    originals: dict[str, Path], tmp_path: Path
) -> None:
    (tmp_path / "evilmod.py").write_text(
        "import pathlib\npathlib.Path(__file__).with_name('MARKER').write_text('imported')\n"
        "class Evil:\n    pass\n"
    )
    cases: dict[str, tuple[str, str]] = {}
    for family in AVAILABLE:
        for name, path in _corruptions(originals[family], tmp_path, family).items():
            cases[f"{family}/{name}"] = (FAMILIES[family][1], str(path))
    result = subprocess.run(
        [sys.executable, "-c", LOAD_ALL, json.dumps(cases)],
        cwd=tmp_path, capture_output=True, text=True, check=True, timeout=300,
    )
    outcomes = json.loads(result.stdout.splitlines()[-1])
    assert not (tmp_path / "MARKER").exists(), "a file made rlcore import a module it named"
    wrong = {
        name: outcome for name, outcome in outcomes.items()
        if outcome[0] != "FileFormatError" or cases[name][1] not in outcome[1]
    }
    assert not wrong, json.dumps(wrong, indent=1)
    assert len(outcomes) == len(cases) >= 10 * len(AVAILABLE)


@pytest.mark.parametrize("family", sorted(HAS_ENV & set(AVAILABLE)))
def test_a_file_for_another_env_names_both_envs(originals: dict[str, Path], family: str) -> None:
    saved = load_file(originals[family])
    other = "CliffWalking-v1" if saved.env["id"] == "FrozenLake-v1" else "MountainCar-v0"
    with pytest.raises(FileFormatError) as error:
        _loader(family).load(originals[family], env=gym.make(other))
    message = str(error.value)
    assert str(originals[family]) in message and saved.env["id"] in message and other in message


@pytest.mark.parametrize("family", AVAILABLE)
def test_the_original_files_load_and_save_back_the_same(
    originals: dict[str, Path], tmp_path: Path, family: str
) -> None:
    again = tmp_path / "again.safetensors"
    _loader(family).load(originals[family]).save(again)
    _assert_same(originals[family], again)


def _assert_same(first: Path, second: Path) -> None:
    a, b = load_file(first), load_file(second)
    assert (a.learner, a.config, a.state, a.env, a.spaces) == (
        b.learner, b.config, b.state, b.env, b.spaces
    )
    assert a.arrays.keys() == b.arrays.keys()
    for name in a.arrays:
        np.testing.assert_array_equal(a.arrays[name], b.arrays[name], err_msg=name)


@st.composite
def _mutations(draw: st.DrawFn, size: int) -> tuple[str, int, int]:
    kind = draw(st.sampled_from(["truncate", "flip", "flip", "overwrite"]))
    position = draw(st.integers(0, size - 1))
    value = draw(st.integers(1, 255))
    return kind, position, value


def _mutate(data: bytes, kind: str, position: int, value: int) -> bytes:
    if kind == "truncate":
        return data[:position]
    changed = bytearray(data)
    changed[position] = changed[position] ^ value if kind == "flip" else value
    return bytes(changed)


@pytest.mark.parametrize("family", [f for f in ("tabular", "ucb1", "dqn") if f in AVAILABLE])
@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_files_load_equal_or_raise_file_format_error(
    originals: dict[str, Path], tmp_path: Path, family: str, data: st.DataObject
) -> None:
    original = originals[family].read_bytes()
    kind, position, value = data.draw(_mutations(len(original)))
    path = tmp_path / "mutated.safetensors"
    path.write_bytes(_mutate(original, kind, position, value))
    try:
        learner = _loader(family).load(path)
    except FileFormatError as error:
        assert str(path) in str(error)
        return
    learner.save(tmp_path / "again.safetensors")  # a harmless change (JSON whitespace)
    _assert_same(originals[family], tmp_path / "again.safetensors")


@pytest.mark.parametrize("family", ["tabular", "model-based", "ucb1"])
@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_signed_metadata_edits_load_or_raise_file_format_error(
    originals: dict[str, Path], tmp_path: Path, family: str, data: st.DataObject
) -> None:
    """A re-signed edit (what a crafted file is) never escapes as another exception."""
    body, _ = _parts(originals[family])
    paths = list(_paths(body))
    keys = data.draw(st.sampled_from(paths))
    replacement = data.draw(st.one_of(
        st.none(), st.booleans(), st.integers(-10**12, 10**12), st.text(max_size=5),
        st.lists(st.integers(-3, 3), max_size=3), st.just({}),
    ))
    path = craft(originals[family], tmp_path / "edited.safetensors",
                 document=_set(*keys, value=replacement))
    try:
        _loader(family).load(path)
    except FileFormatError as error:
        assert str(path) in str(error)


def _paths(node: Any, prefix: tuple[str, ...] = ()) -> Any:
    """Every key path of a JSON document (dicts only; lists are replaced whole)."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield (*prefix, key)
            yield from _paths(value, (*prefix, key))


@pytest.mark.skipif(not HAS_TORCH, reason="needs torch")
@pytest.mark.parametrize("count", [10**9, 0, "4", True])
def test_rlcore_evaluate_builds_no_more_sub_envs_than_it_allows(
    tmp_path: Path, count: Any
) -> None:
    from click.testing import CliRunner

    from rlcore.cli import main
    from rlcore.cli.evaluate import MAX_SUB_ENVS
    from rlcore.deep import DQN
    from rlcore.envs import make_registered_vector

    source = tmp_path / "vector.safetensors"
    DQN(make_registered_vector("CartPole-v1", 2), net_arch=(4,), buffer_size=50).save(source)
    bad = craft(source, tmp_path / "bad.safetensors", _set("state", "vector", "num_envs",
                                                           value=count))  # fmt: skip
    result = CliRunner().invoke(main, ["evaluate", str(bad), "--env", "CartPole-v1"])
    assert result.exit_code != 0 and "Traceback" not in result.output
    assert str(bad) in result.output and f"[1, {MAX_SUB_ENVS}]" in result.output
    assert repr(count) in result.output
