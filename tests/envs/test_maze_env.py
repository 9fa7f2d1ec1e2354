"""The paper's 10x10 maze: layout, distances, rules, noise, seeding, rendering."""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env

import sb3_vlog.envs  # noqa: F401  (registers the ids)
from sb3_vlog.envs.maze import GOAL, MAZE_CELLS, START, MazeEnv, goal_distances, transition_table

SHARED_MAZE = Path(__file__).resolve().parents[3] / "shared" / "data" / "maze" / "maze2d_10x10.npy"

# dist[x][y] as printed in shared/data/maze/README.md
README_DISTANCES = np.array(
    [
        [62, 59, 58, 57, 56, 55, 54, 15, 14, 13],
        [61, 60, 59, 40, 41, 42, 53, 10, 11, 12],
        [62, 61, 60, 39, 40, 43, 52, 9, 8, 7],
        [63, 62, 31, 38, 41, 42, 51, 50, 49, 6],
        [28, 29, 30, 37, 16, 43, 44, 45, 48, 5],
        [27, 30, 35, 36, 15, 14, 13, 46, 47, 4],
        [26, 31, 34, 15, 14, 13, 12, 11, 10, 3],
        [25, 32, 33, 16, 15, 8, 7, 8, 9, 2],
        [24, 23, 20, 19, 16, 7, 6, 3, 2, 1],
        [23, 22, 21, 18, 17, 6, 5, 4, 1, 0],
    ]
)


@pytest.mark.skipif(not SHARED_MAZE.exists(), reason="shared/data/maze is not available")
def test_embedded_layout_equals_the_shared_file():
    np.testing.assert_array_equal(MAZE_CELLS, np.load(SHARED_MAZE))


def test_bfs_distances_equal_the_readme_table():
    dist = goal_distances(MAZE_CELLS, GOAL)
    np.testing.assert_array_equal(dist, README_DISTANCES)
    assert dist.max() == 63
    np.testing.assert_array_equal(MazeEnv().distances, README_DISTANCES)


def test_moves_are_symmetric_and_walls_block():
    table = transition_table(MAZE_CELLS)
    opposite = {0: 1, 1: 0, 2: 3, 3: 2}
    for x in range(10):
        for y in range(10):
            for a in range(4):
                nx, ny = table[x, y, a]
                if (nx, ny) != (x, y):
                    assert abs(nx - x) + abs(ny - y) == 1
                    assert tuple(table[nx, ny, opposite[a]]) == (x, y)
    # from the start only east is open (north is the border, the south wall is closed on both sides)
    assert [tuple(table[0, 0, a]) for a in range(4)] == [(0, 0), (0, 0), (1, 0), (0, 0)]


def test_check_env():
    check_env(MazeEnv())


def _shortest_path_actions(env: MazeEnv) -> list[int]:
    table = transition_table(MAZE_CELLS)
    cell, actions = START, []
    while cell != GOAL:
        a = next(a for a in range(4) if env.distances[tuple(table[cell][a])] == env.distances[cell] - 1)
        actions.append(a)
        cell = tuple(int(v) for v in table[cell][a])
    return actions


def test_shortest_path_reaches_goal_with_paper_rewards():
    env = gym.make("sb3_vlog/Maze-v0")
    obs, info = env.reset(seed=0)
    assert tuple(info["cell"]) == START and info["distance"] == 62
    actions = _shortest_path_actions(env.unwrapped)
    assert len(actions) == 62
    total, distances = 0.0, [info["distance"]]
    for i, a in enumerate(actions):
        obs, reward, terminated, truncated, info = env.step(a)
        total += reward
        distances.append(info["distance"])
        np.testing.assert_allclose(obs["oracle"], [*info["cell"], info["distance"] / 63], rtol=0, atol=1e-6)
        assert np.all(np.abs(obs["observation"] - info["cell"]) <= 0.5)
        assert terminated == (i == len(actions) - 1) and not truncated
    assert tuple(info["cell"]) == GOAL
    assert distances == list(range(62, -1, -1))
    assert total == pytest.approx(1.0 - 0.001 * 61)


def test_executor_noise_is_uniform_and_fresh():
    env = MazeEnv()
    env.reset(seed=1)
    offsets = []
    for _ in range(4000):
        obs, _, terminated, truncated, info = env.step(int(env.action_space.sample()))
        offsets.append(obs["observation"] - info["cell"])
        if terminated or truncated:
            env.reset()
    offsets = np.array(offsets)
    assert offsets.min() >= -0.5 and offsets.max() < 0.5
    np.testing.assert_allclose(offsets.mean(axis=0), 0.0, atol=0.02)
    np.testing.assert_allclose(offsets.var(axis=0), 1 / 12, atol=0.006)
    # fresh every step: consecutive offsets are uncorrelated
    assert abs(np.corrcoef(offsets[:-1, 0], offsets[1:, 0])[0, 1]) < 0.05


def test_reset_seed_reproduces_trajectory():
    actions = np.random.default_rng(0).integers(4, size=300)

    def run(seed: int) -> np.ndarray:
        env = MazeEnv()
        obs, _ = env.reset(seed=seed)
        rows = [np.concatenate([obs["observation"], obs["oracle"]])]
        for a in actions:
            obs, r, term, trunc, _ = env.step(int(a))
            rows.append(np.concatenate([obs["observation"], obs["oracle"], [r, term, trunc]]))
            if term or trunc:
                obs, _ = env.reset()
        return np.concatenate(rows)

    np.testing.assert_array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


def test_truncation_is_an_option():
    env = MazeEnv(max_episode_steps=10)
    env.reset(seed=0)
    for step in range(1, 11):
        _, _, terminated, truncated, _ = env.step(0)  # north from (0, 0): blocked
        assert not terminated and truncated == (step == 10)
    assert gym.make("sb3_vlog/Maze-v0").unwrapped.max_episode_steps == 5000


def test_render_draws_goal_and_robot():
    env = MazeEnv(render_mode="rgb_array", cell_pixels=20)
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (200, 200, 3) and img.dtype == np.uint8
    assert tuple(img[9 * 20 + 10, 9 * 20 + 4]) == (120, 200, 120)  # goal cell (x=9 column, y=9 row)
    assert tuple(img[10, 10 + 5]) == (210, 50, 50)  # robot disc at (0, 0), beside the noise dot
    with pytest.warns(UserWarning, match="render_mode"):
        assert MazeEnv().render() is None


@pytest.mark.parametrize(
    "kwargs", [{"max_episode_steps": 0}, {"render_mode": "human"}, {"cell_pixels": 2}, {"max_episode_steps": True}]
)
def test_bad_options_raise(kwargs):
    with pytest.raises(ValueError):
        MazeEnv(**kwargs)


def test_bad_action_raises():
    env = MazeEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(4)
