"""The envs as RL libraries expect them: registration in fresh processes, the Box variants,
gymnasium's checker on every id, rendering, pickling."""

from __future__ import annotations

import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env

import f16rl  # noqa: F401  (registers the envs)
from f16rl.model import states as S
from f16rl.plants import Dynamics, Plant, Termination
from f16rl.tasks import ALL_ENV_IDS, BOX_ENV_IDS, ENV_IDS
from f16rl.tasks.envs import FRAME_SIZE_PX, NON_FINITE_REWARD, OBSERVATION_BOUND

#: the checker's advice for Box actions; ours are in physical units on purpose
NORMALISED_ACTION_ADVICE = "symmetric and normalized space"
BOX_TWIN = {box: next(d for d, t in ENV_IDS.items() if t == task) for box, task in BOX_ENV_IDS.items()}


def strict_check(env) -> None:
    """gymnasium's check_env with every warning but the action-normalisation advice an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=f".*{NORMALISED_ACTION_ADVICE}")
        check_env(env)


@pytest.mark.parametrize("env_id", list(ALL_ENV_IDS))
def test_every_env_passes_gymnasium_checker_with_rendering(env_id):
    env = gym.make(env_id, plant="linear")
    strict_check(env.unwrapped)  # includes render_mode="rgb_array" through the spec
    env.close()


@pytest.mark.jsbsim
def test_box_env_on_jsbsim_passes_gymnasium_checker():
    env = gym.make("f16rl/QDeltaE-Box-v0", plant="jsbsim")
    strict_check(env.unwrapped)
    env.close()


def test_fresh_process_finds_the_envs_by_module_id_and_after_import_f16rl():
    # gymnasium 1.x has no entry-point plugins: the documented "module:id" form imports f16rl
    code = (
        "import sys, gymnasium as gym\n"
        "assert 'f16rl' not in sys.modules\n"
        "env = gym.make('f16rl:f16rl/QDeltaE-v0')\n"
        "env.reset(seed=0); env.step(12)\n"
        "env = gym.make('f16rl/QDeltaE-Box-v0')  # registered by the import above\n"
        "assert env.spec.max_episode_steps == 2000\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
    code = "import f16rl, gymnasium as gym\nfor i in %r: gym.make(i)\n" % list(ALL_ENV_IDS)
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


@pytest.mark.parametrize("box_id", list(BOX_ENV_IDS))
def test_box_variant_flies_as_its_discrete_twin(box_id):
    # same seed -> same reference; the Box action = the discrete action's value -> same
    # states, rewards, terminations and info
    twin = gym.make(BOX_TWIN[box_id], plant="linear")
    box = gym.make(box_id, plant="linear")
    values = twin.unwrapped.action_disc.values
    _, i_twin = twin.reset(seed=4)
    _, i_box = box.reset(seed=4)
    assert i_twin["reference"] == i_box["reference"]
    actions = np.repeat(np.random.default_rng(0).integers(len(values), size=8), 40)  # each held 0.4 s
    for a in actions.tolist():
        _, r_twin, t_twin, _, i_twin = twin.step(a)
        _, r_box, t_box, _, i_box = box.step(np.array([values[a]]))  # float64: the exact value
        assert (r_twin, t_twin, i_twin["reference"]) == (r_box, t_box, i_box["reference"])
        np.testing.assert_array_equal(i_twin["state"], i_box["state"])
        if t_twin:
            break


def test_box_observation_is_the_scaled_error_reference_state_and_rate():
    env = gym.make("f16rl/GammaQ-Box-v0", plant="linear")
    u = env.unwrapped
    from f16rl.learning.config import default_config

    timescale_s = default_config().timescale_s("gamma_q")  # this aircraft's, by the thesis' rule
    np.testing.assert_allclose(u.observation_scale, [20.0, 20.0, 20.0, 20.0 / timescale_s])
    obs, info = env.reset(seed=2)
    gamma_prev = 0.0
    for _ in range(120):
        obs, reward, *_, info = env.step(np.array([3.0], dtype=np.float32))
        gamma = info["state"][S.GAMMA]
        expected = np.array([info["error"], info["reference"], gamma, (gamma - gamma_prev) / S.DT_S])
        assert obs.dtype == np.float32 and env.observation_space.contains(obs)
        np.testing.assert_array_equal(obs, (expected / u.observation_scale).astype(np.float32))
        assert reward == -abs(info["error"])
        gamma_prev = gamma


def test_box_action_is_clipped_to_its_physical_range_and_checked():
    env = gym.make("f16rl/QDeltaE-Box-v0", plant="linear")
    assert (env.action_space.low[0], env.action_space.high[0]) == (np.float32(-12.4), np.float32(12.4))
    traces = []
    for a in (100.0, 12.4):
        env.reset(seed=0)
        traces.append([env.step(np.array([a]))[4]["state"] for _ in range(20)])
    np.testing.assert_array_equal(traces[0], traces[1])
    for bad in (np.array([np.nan]), np.zeros(2), 1.0):
        with pytest.raises(ValueError):
            env.step(bad)


def test_box_observation_stays_in_its_space_when_clipped_and_through_an_envelope_exit():
    env = gym.make("f16rl/FlatAltitude-Box-v0", plant="linear")
    ends = {}
    for elevator_deg in (-2.5, 2.5):  # a climb far beyond the scales; a nose-down envelope exit
        env.reset(seed=0)
        largest = 0.0
        while True:
            obs, _, term, trunc, info = env.step(np.array([elevator_deg], dtype=np.float32))
            assert env.observation_space.contains(obs)
            largest = max(largest, np.abs(obs).max())
            if term or trunc:
                break
        ends[elevator_deg] = (term, trunc, info["termination"], largest)
    assert ends[-2.5] == (False, True, "NONE", OBSERVATION_BOUND)  # clipped, flown to the time limit
    assert ends[2.5][0] and ends[2.5][2] == "ALPHA_LIMIT"


class NaNPlant(Plant):
    """A plant whose state turns non-finite at the first step."""

    name = "nan"

    def reset(self, dynamics=None):
        self._x = np.zeros(S.N_STATES)
        return self._x.copy()

    def step(self, u):
        self._x = np.full(S.N_STATES, np.nan)
        return self._x.copy()

    def set_dynamics(self, dynamics):
        pass

    state = property(lambda self: self._x.copy())
    termination = property(lambda self: Termination.NONE if np.isfinite(self._x).all() else Termination.NON_FINITE)
    dynamics = property(lambda self: Dynamics())


@pytest.mark.parametrize("box_id", ["f16rl/QDeltaE-Box-v0", "f16rl/FlatAltitude-Box-v0"])
def test_a_non_finite_state_terminates_inside_the_observation_space(box_id):
    env = gym.make(box_id, plant=NaNPlant(), disable_env_checker=True)
    env.reset(seed=0)
    obs, reward, term, _, info = env.step(np.zeros(1, dtype=np.float32))
    assert env.observation_space.contains(obs) and not np.any(obs[:1])  # error reads 0
    assert (reward, term, info["termination"]) == (NON_FINITE_REWARD, True, "NON_FINITE")


def test_render_returns_a_frame_that_follows_the_episode():
    env = gym.make("f16rl/QDeltaE-Box-v0", plant="linear", render_mode="rgb_array")
    assert gym.make("f16rl/QDeltaE-v0").unwrapped.render() is None  # no render mode, no frame
    env.reset(seed=1)
    first = env.render()
    w, h = FRAME_SIZE_PX
    assert first.shape == (h, w, 3) and first.dtype == np.uint8
    for _ in range(150):
        env.step(np.array([-2.0], dtype=np.float32))
    later = env.render()
    assert later.shape == first.shape and not np.array_equal(first, later)


def test_record_video_writes_a_video(tmp_path):
    pytest.importorskip("moviepy")  # gymnasium's RecordVideo needs it (not a project dependency)
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(gym.make("f16rl/QDeltaE-Box-v0", render_mode="rgb_array", max_episode_steps=30),
                      str(tmp_path), disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        *_, term, trunc, _ = env.step(env.action_space.sample())
        done = term or trunc
    env.close()
    assert list(tmp_path.glob("*.mp4"))


def _fly(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, term, info["state"]))
    return out


def _same(a, b) -> bool:
    return pickle.dumps(a) == pickle.dumps(b)  # exact, arrays included


@pytest.mark.jsbsim
def test_jsbsim_env_pickles_and_rebuilds_its_fdm():
    from f16rl.plants import make_plant

    env = gym.make("f16rl/QDeltaE-Box-v0", plant="jsbsim")
    actions = [np.array([v], dtype=np.float32) for v in np.linspace(-3.0, 3.0, 60)]
    _fly(env, 3, actions[:20])  # mid-episode
    clone = pickle.loads(pickle.dumps(env))
    with pytest.raises(ResetNeeded):
        clone.step(actions[0])  # JSBSim's mid-episode state is not carried over
    assert clone.unwrapped.plant.name == "jsbsim"
    assert _same(_fly(env, 7, actions), _fly(clone, 7, actions))
    # a plant passed in as an object (it sits in the env's spec too)
    env = gym.make("f16rl/QDeltaE-v0", plant=make_plant("jsbsim"))
    clone = pickle.loads(pickle.dumps(env))
    assert _same(_fly(env, 5, [3, 20] * 20), _fly(clone, 5, [3, 20] * 20))


def test_linear_env_pickles_mid_episode():
    env = gym.make("f16rl/GammaQ-Box-v0", plant="linear", render_mode="rgb_array")
    actions = [np.array([v], dtype=np.float32) for v in np.linspace(-4.0, 4.0, 50)]
    _fly(env, 1, actions)
    env.render()  # a figure exists: it is not pickled, the clone draws its own
    clone = pickle.loads(pickle.dumps(env))
    rest = [env.step(a) for a in actions]
    assert _same(rest, [clone.step(a) for a in actions])
    assert clone.render().shape == env.render().shape
