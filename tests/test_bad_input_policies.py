"""Bad policy files: malformed zips and sidecars are refused in one line (ConfigError from the
library, exit 2 from ``softtwin animate``), a crafted pickle is never run."""

from __future__ import annotations

import io
import json
import pickle
import zipfile
from pathlib import Path

import gymnasium as gym
import pytest

import softtwin  # noqa: F401  (registers the environments)
from softtwin.cli import main
from softtwin.config import ConfigError
from softtwin.policies import PolicyRunner, load_ppo_policy, policy_sidecar

pytest.importorskip("stable_baselines3", reason="the [rl] extra; `make test` installs it")
torch = pytest.importorskip("torch")

ENV_ID = "softtwin/GripperControl-v0"


@pytest.fixture(scope="module")
def good_zip(tmp_path_factory) -> Path:
    from stable_baselines3 import PPO

    env = gym.make(ENV_ID)
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=32,
        batch_size=32,
        n_epochs=1,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [8, 8]},
    )
    path = tmp_path_factory.mktemp("ppo") / "good.zip"
    model.save(path)
    return path


def rewrite(src: Path, dst: Path, data=None, weights=None, drop=()) -> Path:
    """A copy of the zip ``src`` with its JSON data or its weights changed."""
    with zipfile.ZipFile(src) as z:
        files = {n: z.read(n) for n in z.namelist() if n not in drop}
    if data is not None:
        files["data"] = data(json.loads(files["data"])) if callable(data) else data
        if not isinstance(files["data"], bytes):
            files["data"] = json.dumps(files["data"]).encode()
    if weights is not None:
        files["policy.pth"] = weights
    with zipfile.ZipFile(dst, "w") as z:
        for name, blob in files.items():
            z.writestr(name, blob)
    return dst


def with_key(key, value):
    def change(d):
        d[key] = value
        return d

    return change


def tensor_file(obj) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


class _RunsCode:
    """Unpickling this would call print; weights_only loading must refuse it."""

    def __reduce__(self):
        return (print, ("the pickle ran",))


def crafted_pickle() -> bytes:
    buf = io.BytesIO()
    torch.save({"x": _RunsCode()}, buf)
    return buf.getvalue()


def _state(good_zip):
    with zipfile.ZipFile(good_zip) as z:
        return torch.load(io.BytesIO(z.read("policy.pth")), weights_only=True)


CASES = {
    "data is a list": dict(data=b"[1, 2]"),
    "data is not JSON": dict(data=b"{oops"),
    "no data": dict(drop=("data",)),
    "no weights": dict(drop=("policy.pth",)),
    "policy_kwargs a list": dict(data=with_key("policy_kwargs", [1, 2])),
    "policy_kwargs pickled": dict(
        data=with_key("policy_kwargs", {":type:": "<class 'dict'>", ":serialized:": "gAR9lC4="})
    ),
    "bogus kwarg": dict(data=with_key("policy_kwargs", {"bogus": 1})),
    "net_arch a string": dict(data=with_key("policy_kwargs", {"net_arch": "64"})),
    "net_arch of zero": dict(data=with_key("policy_kwargs", {"net_arch": [0]})),
    "log_std_init NaN": dict(data=with_key("policy_kwargs", {"log_std_init": float("nan")})),
    "observation_space a string": dict(data=with_key("observation_space", "Box")),
    "shape of strings": dict(data=with_key("observation_space", {"_shape": ["7"]})),
    "use_sde a string": dict(data=with_key("use_sde", "yes")),
    "not PPO": dict(data=with_key("policy_class", "DQN")),
    "weights garbage": dict(weights=b"\x00garbage\xff" * 10),
    "weights a list": dict(weights=tensor_file([1, 2, 3])),
    "weights of lists": dict(weights=tensor_file({"mlp_extractor.policy_net.0.weight": [1.0]})),
    "weights misnamed": dict(weights=tensor_file({"w": torch.zeros(3)})),
    "crafted pickle": dict(weights=crafted_pickle()),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_malformed_zips_are_refused(good_zip, tmp_path, case, capsys):
    bad = rewrite(good_zip, tmp_path / "bad.zip", **CASES[case])
    env = gym.make(ENV_ID)
    with pytest.raises(ConfigError, match=f"policy {bad}"):
        load_ppo_policy(bad, env.observation_space, env.action_space)
    assert "the pickle ran" not in capsys.readouterr().out


def test_nan_and_mismatched_weights_are_refused(good_zip, tmp_path):
    env = gym.make(ENV_ID)
    state = _state(good_zip)
    name = next(k for k, v in state.items() if v.is_floating_point())
    nan = dict(state)
    nan[name] = torch.full_like(state[name], float("nan"))
    bad = rewrite(good_zip, tmp_path / "nan.zip", weights=tensor_file(nan))
    with pytest.raises(ConfigError, match="NaN or infinity"):
        load_ppo_policy(bad, env.observation_space, env.action_space)
    wide = dict(state)
    wide[name] = torch.zeros(*[n + 1 for n in state[name].shape])
    bad = rewrite(good_zip, tmp_path / "wide.zip", weights=tensor_file(wide))
    with pytest.raises(ConfigError, match="do not fit"):
        load_ppo_policy(bad, env.observation_space, env.action_space)
    # the untouched zip loads
    assert load_ppo_policy(good_zip, env.observation_space, env.action_space) is not None


SIDECARS = {
    "a list": [1],
    "unknown key": {"surprise": 1},
    "env_kwargs a list": {"env_kwargs": [1]},
    "unknown env kwarg": {"env_kwargs": {"max_steps": 5}},
    "config a number": {"env_kwargs": {"config": 3}},
    "action_mode a list": {"action_mode": ["full-speed"]},
    "obs_norm a string": {"obs_norm": "none"},
    "obs_norm missing clip": {"obs_norm": {"mean": [0.0], "var": [1.0], "epsilon": 1e-8}},
    "obs_norm strings": {"obs_norm": {"mean": ["0"], "var": [1.0], "epsilon": 1e-8, "clip": 10}},
    "obs_norm negative var": {
        "obs_norm": {"mean": [0.0], "var": [-1.0], "epsilon": 1e-8, "clip": 10}
    },
    "obs_norm NaN clip": {
        "obs_norm": {"mean": [0.0], "var": [1.0], "epsilon": 1e-8, "clip": float("nan")}
    },
    "obs_norm zero var and epsilon": {
        "obs_norm": {"mean": [0.0], "var": [0.0], "epsilon": 0.0, "clip": 10}
    },
}


@pytest.mark.parametrize("case", sorted(SIDECARS))
def test_malformed_sidecars_are_refused(tmp_path, case):
    (tmp_path / "m.softtwin.json").write_text(json.dumps(SIDECARS[case]))
    with pytest.raises(ConfigError, match="m.softtwin.json"):
        policy_sidecar(tmp_path / "m.zip")


def test_a_sidecar_whose_normalisation_does_not_fit_is_refused(good_zip):
    env = gym.make(ENV_ID)
    norm = {"mean": [0.0] * 3, "var": [1.0] * 3, "epsilon": 1e-8, "clip": 10.0}
    with pytest.raises(ConfigError, match="do not fit the observations"):
        PolicyRunner(good_zip, env.observation_space, env.action_space, norm)
    with pytest.raises(ConfigError, match="action_mode"):
        PolicyRunner(good_zip, env.observation_space, env.action_space, None, ["x"])


@pytest.mark.parametrize("case", ["crafted pickle", "bogus kwarg", "observation_space a string"])
def test_animate_refuses_a_bad_policy_in_one_line(good_zip, tmp_path, case, capsys):
    bad = rewrite(good_zip, tmp_path / "bad.zip", **CASES[case])
    out = tmp_path / "a.gif"
    code = main(["animate", "--policy", str(bad), "--duration", "0.2", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 2, captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("softtwin: error: policy "), captured.err
    assert "the pickle ran" not in captured.out and not out.exists()


def test_animate_refuses_a_bad_sidecar_in_one_line(good_zip, tmp_path, capsys):
    policy = tmp_path / "p.zip"
    policy.write_bytes(good_zip.read_bytes())
    (tmp_path / "p.softtwin.json").write_text(json.dumps({"env_kwargs": {"omega_limit": "x"}}))
    code = main(
        ["animate", "--policy", str(policy), "--duration", "0.2", "--out", str(tmp_path / "x.gif")]
    )
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err


def test_pickle_module_is_not_what_loads_the_weights(good_zip, tmp_path, monkeypatch):
    """The loader never calls pickle.loads on the file: a crafted pickle stays inert."""
    called = []
    monkeypatch.setattr(pickle, "loads", lambda *a, **k: called.append(1))
    bad = rewrite(good_zip, tmp_path / "bad.zip", weights=crafted_pickle())
    env = gym.make(ENV_ID)
    with pytest.raises(ConfigError):
        load_ppo_policy(bad, env.observation_space, env.action_space)
    assert not called
