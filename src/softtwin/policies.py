"""Policies for the control environments: the open-loop baseline, evaluation and saved PPO.

This module owns what acts on ``softtwin/GripperControl-v0`` from outside: the paper's
constant-speed grasp command as a policy (:class:`OpenLoopGrasp`), the evaluation of any policy
over seeded episodes (:func:`evaluate_policy`, :class:`EpisodeStats`), and the pickle-free
loading of a Stable-Baselines3 PPO policy with its JSON sidecar (:func:`policy_sidecar`,
:func:`load_ppo_policy`, :class:`PolicyRunner`), which ``softtwin animate`` and the examples use.
It sits above the environments and uses them only through their public interface (settings,
``reset``, ``step``); Stable-Baselines3 and torch are imported only when a policy file is read.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from softtwin.config import ConfigError
from softtwin.envs.settings import ControlSettings
from softtwin.model.command import check_speed

__all__ = [
    "OpenLoopGrasp",
    "EpisodeStats",
    "evaluate_policy",
    "MAX_POLICY_BYTES",
    "POLICY_KWARGS",
    "SIDECAR_ENV_KEYS",
    "SIDECAR_KEYS",
    "policy_sidecar",
    "load_ppo_policy",
    "PolicyRunner",
]


class OpenLoopGrasp:
    """The paper's constant-speed grasp command as a policy of the control environments.

    At the reset of an episode with targets ``target`` (F,) rad, every pump ``j`` is given
    ``n_j = round(travel_j / (speed * dt))`` control periods at ``speed`` and then stands still,
    ``travel_j`` being the motor travel that brings its nominal fingers to their target
    (:func:`softtwin.model.pump.travel_for_target`). So the motor stops at the control step
    nearest to where the paper's command stops it (a travel error of at most half a step,
    ``speed * dt / 2``); it never runs below ``speed``, which keeps the uncertainty of the fast
    motion. On the physical tier, whose motor slows under load, ``n_j`` is the control step
    nearest to where the nominal gripper's travel reaches the tier's planned travel
    (:func:`softtwin.envs.physical.open_loop_steps`). It ignores the observations: an open-loop
    baseline for learned policies.

    Parameters
    ----------
    settings : ControlSettings
        The environment's settings (``env.unwrapped.settings``).
    speed : float
        Motor speed of the grasp, rad/s, in (0, max_speed] and outside the action deadband.

    >>> import gymnasium as gym, softtwin
    >>> env = gym.make("softtwin/GripperControl-v0")
    >>> obs, info = env.reset(seed=0)
    >>> policy = OpenLoopGrasp(env.unwrapped.settings, speed=6.283185307179586)
    >>> policy.reset(info["target"])
    >>> float(policy(obs)[0])
    1.0
    """

    def __init__(self, settings: ControlSettings, speed: float):
        a = settings.arrays
        speed = check_speed(a, speed)
        frac = speed / a.max_speed
        if np.any(frac < settings.action_deadband):
            raise ConfigError(
                f"speed = {speed!r} rad/s: inside the action deadband "
                f"({settings.action_deadband} of max_speed), the motor would not move"
            )
        self.settings = settings
        self.speed = speed
        self._action = frac.astype(np.float32)
        self._zero = np.zeros(a.n_pumps, dtype=np.float32)
        self.steps = np.zeros(a.n_pumps, dtype=np.int64)
        self._k = 0

    def reset(self, target) -> None:
        """Plan the episode for ``target``.

        Parameters
        ----------
        target : float or array_like
            The episode's target angle, rad: one, or one per finger (``info["target"]``).
        """
        from softtwin.envs.physical import is_physical, open_loop_steps

        if is_physical(self.settings.config):
            # the motor slows under load there: the steps come from the nominal gripper's travel
            self.steps = open_loop_steps(self.settings, target, self.speed)
        else:
            from softtwin.model.pump import travel_for_target

            travel = travel_for_target(self.settings.arrays, target)
            period = self.settings.control_period
            self.steps = np.rint(travel / (self.speed * period)).astype(np.int64)
        self._k = 0

    def __call__(self, obs=None) -> np.ndarray:
        """The action of the next step (the observation is not used).

        Parameters
        ----------
        obs : numpy.ndarray, optional
            The observation (ignored).

        Returns
        -------
        numpy.ndarray
            (P,) float32 normalised motor speeds.
        """
        out = np.where(self._k < self.steps, self._action, self._zero)
        self._k += 1
        return out


@dataclass
class EpisodeStats:
    """Per-episode results of :func:`evaluate_policy`.

    Attributes
    ----------
    seeds : numpy.ndarray
        (episodes,) the reset seed of each episode.
    episode_return : numpy.ndarray
        (episodes,) sum of rewards.
    final_tracking_error : numpy.ndarray
        (episodes,) rad, mean over fingers and over the last ``tail`` steps.
    max_spread_deg : numpy.ndarray
        (episodes,) largest finger spread (max minus min angle) of the episode, degrees.
    cycles : numpy.ndarray
        (episodes, F) completed cycles at the start of each episode.
    """

    seeds: np.ndarray
    episode_return: np.ndarray
    final_tracking_error: np.ndarray
    max_spread_deg: np.ndarray
    cycles: np.ndarray

    def to_dict(self) -> dict[str, float]:
        """Means over the episodes (and the standard error of the mean return)."""
        n = self.episode_return.size
        sem = float(self.episode_return.std(ddof=1) / math.sqrt(n)) if n > 1 else float("nan")
        return {
            "episodes": int(n),
            "mean_return": float(self.episode_return.mean()),
            "sem_return": sem,
            "final_tracking_error_rad": float(self.final_tracking_error.mean()),
            "max_spread_deg": float(self.max_spread_deg.mean()),
        }


def evaluate_policy(
    env, policy, seeds, *, new_gripper_each: bool = True, tail: int = 40
) -> EpisodeStats:
    """Run one episode per seed of a control environment with ``policy`` and measure it.

    Parameters
    ----------
    env
        A ``softtwin/GripperControl-v0`` environment (from ``gymnasium.make``, so that it
        truncates).
    policy
        ``policy(obs) -> action``; if it has a ``reset(target)`` method (as
        :class:`OpenLoopGrasp`), that is called with the episode's targets after each reset.
    seeds
        One reset seed per episode; the same seeds give every policy the same parameter draws
        and targets.
    new_gripper_each
        True: every episode starts with a fresh gripper. False: the first does and the gripper
        then ages over the episodes (softening carries across resets), the environment's
        default behaviour.
    tail
        Steps at the end of an episode over which the final tracking error is averaged.

    Returns
    -------
    EpisodeStats
    """
    seeds = [int(s) for s in seeds]
    n_f = env.unwrapped.settings.n_fingers
    ret = np.zeros(len(seeds))
    err = np.zeros(len(seeds))
    spread = np.zeros(len(seeds))
    cycles = np.zeros((len(seeds), n_f), dtype=np.int64)
    for k, seed in enumerate(seeds):
        fresh = new_gripper_each or k == 0
        obs, info = env.reset(seed=seed, options={"new_gripper": True} if fresh else None)
        cycles[k] = info["cycles"]
        if hasattr(policy, "reset"):
            policy.reset(info["target"])
        errors, worst, total, done = [], 0.0, 0.0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            total += reward
            errors.append(info["tracking_error"])
            worst = max(worst, info["spread"])
            done = terminated or truncated
        ret[k] = total
        err[k] = float(np.mean(errors[-tail:]))
        spread[k] = math.degrees(worst)
    return EpisodeStats(np.array(seeds), ret, err, spread, cycles)


#: Environment arguments a sidecar may set (the rest come from the caller).
SIDECAR_ENV_KEYS = (
    "control_period",
    "substeps",
    "target_range",
    "target_per",
    "domain_randomization",
    "sensor_noise",
    "reward_weights",
    "omega_limit",
    "action_deadband",
)


#: The keys a sidecar may hold: the environment's id and arguments, the action mode, the
#: observation normalisation and the training arguments (kept, not read).
SIDECAR_KEYS = ("env_id", "env_kwargs", "action_mode", "obs_norm", "args")

#: Largest sidecar, zip, or file inside the zip read, bytes.
MAX_POLICY_BYTES = 256 * 2**20

#: The policy_kwargs a PPO zip may carry (plain JSON, each checked for its type).
POLICY_KWARGS = (
    "net_arch",
    "log_std_init",
    "ortho_init",
    "full_std",
    "use_expln",
    "squash_output",
    "share_features_extractor",
    "normalize_images",
)


def policy_sidecar(policy_path: Path) -> dict:
    """The JSON sidecar of a policy file (``FILE.softtwin.json``), or {} when there is none.

    The sidecar is checked against its schema: keys of :data:`SIDECAR_KEYS` only;
    ``env_id`` a string; ``env_kwargs`` an object whose keys are ``config`` (a string) or
    :data:`SIDECAR_ENV_KEYS`; ``action_mode`` a string; ``obs_norm`` an object of ``mean`` and
    ``var`` (lists of finite numbers, ``var`` >= 0), ``epsilon`` (finite, >= 0, with
    ``var + epsilon`` > 0) and ``clip`` (finite, > 0);
    ``args`` an object.

    Parameters
    ----------
    policy_path : Path
        The policy file (``model.zip``); the sidecar is ``model.softtwin.json`` beside it.

    Returns
    -------
    dict
        ``env_kwargs``, ``obs_norm``, ``action_mode`` and what else the writer put there.

    Raises
    ------
    ConfigError
        If the sidecar exists but is not a JSON object of that schema.
    """
    side = Path(policy_path).with_suffix(".softtwin.json")
    if not side.exists():
        return {}
    try:
        if side.stat().st_size > MAX_POLICY_BYTES:
            raise ConfigError(f"{side}: larger than {MAX_POLICY_BYTES} bytes; not a sidecar")
        data = json.loads(side.read_text("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as err:
        raise ConfigError(f"{side}: not a readable JSON sidecar ({err})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{side}: expected a JSON object")
    unknown = sorted(set(data) - set(SIDECAR_KEYS))
    if unknown:
        raise ConfigError(f"{side}: unknown key {unknown[0]!r}; allowed {', '.join(SIDECAR_KEYS)}")
    for key, kind in (("env_id", str), ("action_mode", str), ("env_kwargs", dict), ("args", dict)):
        if key in data and not isinstance(data[key], kind):
            raise ConfigError(f"{side}: {key} = {data[key]!r}: expected a {_kind(kind)}")
    allowed = ("config", *SIDECAR_ENV_KEYS)
    for key, value in data.get("env_kwargs", {}).items():
        if key not in allowed:
            raise ConfigError(f"{side}: env_kwargs.{key}: unknown; allowed {', '.join(allowed)}")
        if key == "config" and not isinstance(value, str):
            raise ConfigError(f"{side}: env_kwargs.config = {value!r}: expected a preset or path")
    if "obs_norm" in data:
        _obs_norm(data["obs_norm"], f"{side}: obs_norm")
    return data


def _kind(kind: type) -> str:
    return {str: "string", dict: "JSON object", list: "list", bool: "boolean"}[kind]


def _obs_norm(norm, where: str) -> tuple[np.ndarray, np.ndarray, float, float]:
    """``mean``, ``var``, ``epsilon`` and ``clip`` of an observation normalisation, checked."""
    if not isinstance(norm, dict) or set(norm) != {"mean", "var", "epsilon", "clip"}:
        raise ConfigError(f"{where}: expected an object of mean, var, epsilon and clip")
    arrays = []
    for key in ("mean", "var"):
        v = norm[key]
        ok = isinstance(v, list) and all(_is_number(x) for x in v)
        a = np.asarray(v, dtype=np.float64) if ok else None
        if a is None or a.ndim != 1 or not np.isfinite(a).all() or (key == "var" and (a < 0).any()):
            raise ConfigError(
                f"{where}.{key}: expected a list of finite numbers{' >= 0' if key == 'var' else ''}"
            )
        arrays.append(a)
    scalars = []
    for key, low in (("epsilon", ">= 0"), ("clip", "> 0")):
        v = norm[key]
        if not (_is_number(v) and math.isfinite(v) and (v > 0 or (v == 0 and key == "epsilon"))):
            raise ConfigError(f"{where}.{key} = {v!r}: expected a finite number {low}")
        scalars.append(float(v))
    if (arrays[1] + scalars[0] <= 0).any():
        raise ConfigError(f"{where}: var + epsilon must be > 0 (it divides the observations)")
    return arrays[0], arrays[1], scalars[0], scalars[1]


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_policy_kwargs(kwargs, where: str) -> dict:
    """The policy_kwargs of a PPO zip as plain keyword arguments, or a ConfigError."""
    if not isinstance(kwargs, dict) or ":serialized:" in kwargs:
        raise ConfigError(
            f"{where}: policy_kwargs are pickled, refusing to load them; "
            "train with plain JSON policy_kwargs (e.g. net_arch, log_std_init)"
        )
    for key, value in kwargs.items():
        if key not in POLICY_KWARGS:
            raise ConfigError(
                f"{where}: policy_kwargs.{key}: not supported; allowed {', '.join(POLICY_KWARGS)}"
            )
        if key == "net_arch":
            ok = _layers(value) or (
                isinstance(value, dict)
                and set(value) <= {"pi", "vf"}
                and all(_layers(v) for v in value.values())
            )
        elif key == "log_std_init":
            ok = _is_number(value) and math.isfinite(value) and abs(value) <= 20
        else:
            ok = isinstance(value, bool)
        if not ok:
            raise ConfigError(f"{where}: policy_kwargs.{key} = {value!r}: not a valid value")
    return kwargs


def _layers(v) -> bool:
    return (
        isinstance(v, list)
        and len(v) <= 16
        and all(isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= 4096 for n in v)
    )


def load_ppo_policy(path: Path, observation_space, action_space):
    """The actor-critic network of a Stable-Baselines3 PPO zip, without unpickling.

    Reads the zip's JSON ``data`` for the policy class, ``use_sde`` and the policy's keyword
    arguments (which must be plain JSON) and loads ``policy.pth`` with
    ``torch.load(weights_only=True)``.

    Parameters
    ----------
    path : Path
        The zip written by ``PPO.save``.
    observation_space, action_space : gymnasium.spaces.Space
        The spaces of the environment the policy acts on.

    Returns
    -------
    stable_baselines3.common.policies.ActorCriticPolicy
        The network, in evaluation mode.

    Raises
    ------
    ConfigError
        If the file is not such a zip, needs pickled settings, carries policy_kwargs outside
        :data:`POLICY_KWARGS`, holds weights that are not a plain state dict of finite
        tensors (a pickle of anything else is refused by ``weights_only``), or does not fit
        the spaces.
    ImportError
        If Stable-Baselines3 / torch are not installed (``pip install softtwin[rl]``).
    """
    import io
    import zipfile

    try:
        import torch
        from stable_baselines3.common.policies import ActorCriticPolicy
    except ImportError as err:
        raise ImportError(
            f"a PPO policy file needs Stable-Baselines3 and torch: pip install 'softtwin[rl]' "
            f"({err})"
        ) from None
    path = Path(path)
    where = f"policy {path}"
    if not path.is_file():
        raise ConfigError(f"{where}: no such file")
    try:
        with zipfile.ZipFile(path) as z:
            for name in ("data", "policy.pth"):
                if z.getinfo(name).file_size > MAX_POLICY_BYTES:
                    raise ConfigError(f"{where}: {name} larger than {MAX_POLICY_BYTES} bytes")
            data = json.loads(z.read("data"))
            weights = z.read("policy.pth")
    except (
        zipfile.BadZipFile,
        KeyError,
        json.JSONDecodeError,
        UnicodeDecodeError,
        RecursionError,
        OSError,
        EOFError,
        NotImplementedError,  # a compression method zipfile lacks
    ) as err:
        raise ConfigError(f"{where}: not a Stable-Baselines3 model zip ({err})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: its data is not a JSON object")
    cls = data.get("policy_class", {})
    if not (isinstance(cls, dict) and "ActorCriticPolicy.__init__" in str(cls.get("__init__", ""))):
        raise ConfigError(f"{where}: not a PPO MlpPolicy (ActorCriticPolicy)")
    kwargs = _check_policy_kwargs(data.get("policy_kwargs", {}), where)
    space = data.get("observation_space", {})
    shape = space.get("_shape") if isinstance(space, dict) else None
    if not isinstance(space, dict) or not (
        shape is None or (isinstance(shape, list) and all(isinstance(n, int) for n in shape))
    ):
        raise ConfigError(f"{where}: observation_space is not a space with a shape")
    if shape is not None and tuple(shape) != observation_space.shape:
        raise ConfigError(
            f"{where}: observations of shape {tuple(shape)}, the environment "
            f"gives {observation_space.shape}"
        )
    use_sde = data.get("use_sde", False)
    if not isinstance(use_sde, bool):
        raise ConfigError(f"{where}: use_sde = {use_sde!r} is not a bool")
    try:
        net = ActorCriticPolicy(
            observation_space, action_space, lr_schedule=lambda _: 0.0, use_sde=use_sde, **kwargs
        )
    except (TypeError, ValueError, AssertionError) as err:
        raise ConfigError(f"{where}: its policy_kwargs do not make a network ({err})") from None
    try:
        state = torch.load(io.BytesIO(weights), map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - UnpicklingError, RuntimeError, EOFError, ...
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ConfigError(
            f"{where}: policy.pth is not a plain state dict of tensors ({first})"
        ) from None
    ok = isinstance(state, dict) and all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()
    )
    if not ok:
        raise ConfigError(f"{where}: policy.pth is not a state dict of named tensors")
    bad = next(
        (k for k, v in state.items() if v.is_floating_point() and not torch.isfinite(v).all()),
        None,
    )
    if bad is not None:
        raise ConfigError(f"{where}: weights {bad} hold NaN or infinity")
    try:
        net.load_state_dict(state)
    except RuntimeError as err:
        first = " ".join(line.strip() for line in str(err).splitlines()[:2])
        raise ConfigError(f"{where}: weights do not fit the environment ({first})") from None
    net.set_training_mode(False)
    return net


class PolicyRunner:
    """Deterministic actions of a PPO policy file for raw observations of the environment.

    ``obs_norm`` (from the sidecar) holds ``mean``, ``var``, ``epsilon`` and ``clip`` of
    Stable-Baselines3's ``VecNormalize``; observations are normalised the same way first.
    ``action_mode`` (from the sidecar): "continuous", or "full-speed" for a policy trained
    through :class:`softtwin.envs.wrappers.FullSpeedActions` (its choices are mapped back).

    Parameters
    ----------
    path : Path
        The PPO zip (see :func:`load_ppo_policy`).
    observation_space, action_space : gymnasium.spaces.Space
        The spaces of the environment (continuous actions, also for a full-speed policy).
    obs_norm : dict, optional
        The sidecar's observation normalisation; None for raw observations.
    action_mode : str, optional
        One of :data:`softtwin.envs.wrappers.ACTION_MODES`.
    """

    def __init__(
        self,
        path,
        observation_space,
        action_space,
        obs_norm: dict | None = None,
        action_mode: str = "continuous",
    ):
        from softtwin.envs.wrappers import ACTION_MODES

        if not isinstance(action_mode, str) or action_mode not in ACTION_MODES:
            raise ConfigError(
                f"policy sidecar action_mode = {action_mode!r}: allowed {', '.join(ACTION_MODES)}"
            )
        self.full_speed = action_mode == "full-speed"
        if self.full_speed:
            import gymnasium as gym

            action_space = gym.spaces.MultiDiscrete([3] * action_space.shape[0])
        self.net = load_ppo_policy(path, observation_space, action_space)
        self.norm = None
        if obs_norm:
            mean, var, eps, clip = _obs_norm(obs_norm, "policy sidecar obs_norm")
            if mean.shape != observation_space.shape or var.shape != observation_space.shape:
                raise ConfigError("policy sidecar obs_norm: mean/var do not fit the observations")
            self.norm = (mean, np.sqrt(var + eps), clip)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action for ``obs`` (the environment's continuous action)."""
        x = np.asarray(obs, dtype=np.float64)
        if self.norm is not None:
            mean, scale, clip = self.norm
            x = np.clip((x - mean) / scale, -clip, clip)
        action, _ = self.net.predict(x.astype(np.float32), deterministic=True)
        if self.full_speed:
            from softtwin.envs.wrappers import full_speed_action

            return full_speed_action(action)
        return action
