"""The 10x10 maze of the VLOG paper (Sec. 5.1) with a noisy-position executor and a distance oracle.

The layout is the sample 10x10 maze of the gym-maze project that the paper used, stored as a bit
set of open walls per cell (``N = 1, E = 2, S = 4, W = 8``), indexed ``MAZE_CELLS[x, y]`` with
``x`` the column (east) and ``y`` the row (south). A move is possible when the neighbour is inside
the grid and the wall is open on either side.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

NORTH, EAST, SOUTH, WEST = 1, 2, 4, 8
"""Wall bits of a cell: a set bit means the wall on that side is open."""

ACTION_NAMES: tuple[str, ...] = ("N", "S", "E", "W")
"""The action order of gym-maze: 0 = north (y - 1), 1 = south (y + 1), 2 = east (x + 1), 3 = west (x - 1)."""

_MOVES: tuple[tuple[int, int, int, int], ...] = (
    # (dx, dy, this cell's bit, the neighbour's opposite bit), in ACTION_NAMES order
    (0, -1, NORTH, SOUTH),
    (0, 1, SOUTH, NORTH),
    (1, 0, EAST, WEST),
    (-1, 0, WEST, EAST),
)

MAZE_CELLS = np.array(
    [
        [2, 4, 2, 1, 1, 1, 1, 4, 4, 2],
        [4, 8, 2, 2, 1, 1, 8, 2, 1, 1],
        [2, 1, 1, 4, 2, 8, 8, 4, 4, 2],
        [4, 8, 2, 8, 4, 2, 8, 1, 1, 2],
        [4, 2, 1, 8, 2, 4, 4, 2, 8, 2],
        [8, 2, 4, 8, 4, 4, 2, 4, 8, 2],
        [8, 2, 8, 4, 2, 1, 1, 1, 1, 2],
        [8, 4, 8, 8, 2, 2, 4, 4, 8, 2],
        [8, 1, 2, 1, 2, 2, 8, 2, 1, 1],
        [4, 8, 1, 8, 1, 4, 8, 1, 4, 8],
    ],
    dtype=np.int64,
)
"""The paper's maze (gym-maze's ``maze2d_10x10``), ``MAZE_CELLS[x, y]`` = open-wall bits of cell (x, y)."""
MAZE_CELLS.setflags(write=False)

START: tuple[int, int] = (0, 0)
GOAL: tuple[int, int] = (9, 9)


def transition_table(cells: np.ndarray) -> np.ndarray:
    """
    The cell reached from every cell by every action.

    :param cells: open-wall bits, shape ``(width, height)``, indexed ``[x, y]``
    :return: int array of shape ``(width, height, 4, 2)``: ``table[x, y, a] = (x', y')``
        (the same cell when the move is blocked)
    """
    width, height = cells.shape
    table = np.empty((width, height, len(_MOVES), 2), dtype=np.int64)
    for x in range(width):
        for y in range(height):
            for a, (dx, dy, bit, opposite) in enumerate(_MOVES):
                nx, ny = x + dx, y + dy
                inside = 0 <= nx < width and 0 <= ny < height
                if inside and (cells[x, y] & bit or cells[nx, ny] & opposite):
                    table[x, y, a] = (nx, ny)
                else:
                    table[x, y, a] = (x, y)
    return table


def goal_distances(cells: np.ndarray, goal: tuple[int, int] = GOAL) -> np.ndarray:
    """
    Shortest-path (breadth-first) distance from every cell to ``goal``.

    :param cells: open-wall bits, indexed ``[x, y]``
    :param goal: the goal cell ``(x, y)``
    :return: int array ``dist[x, y]``
    :raises ValueError: if a cell cannot reach the goal
    """
    table = transition_table(cells)
    dist = np.full(cells.shape, -1, dtype=np.int64)
    dist[goal] = 0
    queue: deque[tuple[int, int]] = deque([goal])
    while queue:
        x, y = queue.popleft()
        # moves are symmetric (a wall open on either side), so neighbours of (x, y) reach it in one step
        for a in range(len(_MOVES)):
            nx, ny = (int(v) for v in table[x, y, a])
            if dist[nx, ny] < 0:
                dist[nx, ny] = dist[x, y] + 1
                queue.append((nx, ny))
    unreachable = np.argwhere(dist < 0)
    if unreachable.size:
        raise ValueError(f"maze cells {unreachable.tolist()} cannot reach the goal {goal}.")
    return dist


class MazeEnv(gym.Env):
    """
    The paper's 10x10 maze (Sec. 5.1): start at (0, 0), reach the goal at (9, 9).

    Observation: a Dict with

    - ``"observation"`` (executor): the robot's cell ``(x, y)`` plus fresh uniform noise in
      ``[-0.5, 0.5)`` on each coordinate every step, float32, shape ``(2,)``;
    - ``"oracle"``: ``(x, y, d_g)``, the exact cell and the shortest-path distance to the goal
      divided by its maximum (63), float32, shape ``(3,)``.

    Actions: ``0 = N, 1 = S, 2 = E, 3 = W`` (gym-maze's order); a move into a wall leaves the robot
    in place. Reward: ``+1`` on reaching the goal (the episode terminates), ``-0.001`` for every
    other step. ``info`` holds the true ``"cell"`` (int array ``(x, y)``) and its ``"distance"``
    (int, steps to the goal); every step's ``info`` also has ``"is_success"`` (the goal was reached),
    which SB3's ``EvalCallback`` turns into a success rate.

    :param max_episode_steps: truncate after this many steps (5000 as in the paper); ``None`` never truncates
    :param render_mode: ``None`` or ``"rgb_array"`` (the maze, the goal in green, the robot in red
        and its noisy executor reading as a dark dot)
    :param cell_pixels: size of a cell in the rendered image
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    observation_space: spaces.Dict
    action_space: spaces.Discrete

    def __init__(
        self,
        max_episode_steps: int | None = 5000,
        render_mode: str | None = None,
        cell_pixels: int = 32,
    ) -> None:
        if max_episode_steps is not None and (isinstance(max_episode_steps, bool) or int(max_episode_steps) < 1):
            raise ValueError(f"max_episode_steps must be a positive int or None, got {max_episode_steps!r}.")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}.")
        if int(cell_pixels) < 8:
            raise ValueError(f"cell_pixels must be at least 8, got {cell_pixels!r}.")
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.render_mode = render_mode
        self.cell_pixels = int(cell_pixels)

        self.cells = MAZE_CELLS
        self.width, self.height = self.cells.shape
        self._next_cell = transition_table(self.cells)
        self.distances = goal_distances(self.cells, GOAL)
        self.max_distance = int(self.distances.max())

        high = np.array([self.width - 0.5, self.height - 0.5], dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(low=-0.5, high=high, dtype=np.float32),
                "oracle": spaces.Box(
                    low=np.zeros(3, dtype=np.float32),
                    high=np.array([self.width - 1, self.height - 1, 1.0], dtype=np.float32),
                    dtype=np.float32,
                ),
            }
        )
        self.action_space = spaces.Discrete(len(_MOVES))
        self._cell = np.array(START, dtype=np.int64)
        self._noisy = np.zeros(2, dtype=np.float32)
        self._steps = 0

    def _observe(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        noise = self.np_random.uniform(-0.5, 0.5, size=2)
        self._noisy = np.clip(self._cell + noise, -0.5, [self.width - 0.5, self.height - 0.5]).astype(np.float32)
        distance = int(self.distances[self._cell[0], self._cell[1]])
        oracle = np.array([self._cell[0], self._cell[1], distance / self.max_distance], dtype=np.float32)
        info = {"cell": self._cell.copy(), "distance": distance}
        return {"observation": self._noisy.copy(), "oracle": oracle}, info

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        self._cell = np.array(START, dtype=np.int64)
        self._steps = 0
        return self._observe()

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if not self.action_space.contains(action):
            raise ValueError(f"MazeEnv action must be an int in [0, {self.action_space.n}), got {action!r}.")
        self._cell = self._next_cell[self._cell[0], self._cell[1], int(action)].copy()
        self._steps += 1
        terminated = bool(self._cell[0] == GOAL[0] and self._cell[1] == GOAL[1])
        reward = 1.0 if terminated else -0.001
        truncated = (not terminated) and self.max_episode_steps is not None and self._steps >= self.max_episode_steps
        obs, info = self._observe()
        info["is_success"] = terminated  # read by SB3's EvalCallback (success rate)
        return obs, reward, terminated, bool(truncated), info

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """The maze as an RGB image (``uint8``, shape ``(10 * cell_pixels, 10 * cell_pixels, 3)``)."""
        if self.render_mode is None:
            gym.logger.warn('MazeEnv.render() needs render_mode="rgb_array" (gymnasium.make(..., render_mode="rgb_array")).')
            return None
        return draw_maze(self.cells, tuple(int(v) for v in self._cell), self._noisy, self.cell_pixels)


def draw_maze(
    cells: np.ndarray,
    robot: tuple[int, ...] | None = None,
    noisy: np.ndarray | None = None,
    cell_pixels: int = 32,
) -> np.ndarray:
    """
    Draw a maze as an RGB image: open floor light, walls dark, goal green, start blue.

    :param cells: open-wall bits, indexed ``[x, y]``
    :param robot: the robot's cell ``(x, y)`` (a red disc), or ``None``
    :param noisy: the executor's noisy position (a dark dot), or ``None``
    :param cell_pixels: size of a cell in pixels
    :return: ``uint8`` image of shape ``(height * cell_pixels, width * cell_pixels, 3)``
    """
    width, height = cells.shape
    cp = cell_pixels
    wall = max(2, cp // 10)
    img = np.full((height * cp, width * cp, 3), 235, dtype=np.uint8)

    def fill(x: int, y: int, color: tuple[int, int, int]) -> None:
        img[y * cp : (y + 1) * cp, x * cp : (x + 1) * cp] = color

    fill(*START, (190, 215, 245))
    fill(*GOAL, (120, 200, 120))
    dark = (40, 40, 40)
    table = transition_table(cells)
    for x in range(width):
        for y in range(height):
            x0, y0 = x * cp, y * cp
            for a, (dx, dy, _, _) in enumerate(_MOVES):
                blocked = tuple(table[x, y, a]) == (x, y)
                if not blocked:
                    continue
                if dy == -1:
                    img[y0 : y0 + wall, x0 : x0 + cp] = dark
                elif dy == 1:
                    img[y0 + cp - wall : y0 + cp, x0 : x0 + cp] = dark
                elif dx == 1:
                    img[y0 : y0 + cp, x0 + cp - wall : x0 + cp] = dark
                else:
                    img[y0 : y0 + cp, x0 : x0 + wall] = dark
    rows, cols = np.mgrid[0 : height * cp, 0 : width * cp]
    if robot is not None:
        cx, cy = (robot[0] + 0.5) * cp, (robot[1] + 0.5) * cp
        img[(cols + 0.5 - cx) ** 2 + (rows + 0.5 - cy) ** 2 <= (0.3 * cp) ** 2] = (210, 50, 50)
    if noisy is not None:
        nx, ny = (float(noisy[0]) + 0.5) * cp, (float(noisy[1]) + 0.5) * cp
        img[(cols + 0.5 - nx) ** 2 + (rows + 0.5 - ny) ** 2 <= (0.1 * cp) ** 2] = (20, 20, 20)
    return img
