"""Reference-side helpers for the maze conformance tests: minigrid rollouts, layout statistics."""

from collections import Counter, deque

import numpy as np
from scipy import ndimage

from envs.maze import constants as C

DIRS = [(1, 0), (0, 1), (-1, 0), (0, -1)]
# random actions are biased towards the ones that change the world
RANDOM_P = np.array([0.1, 0.1, 0.3, 0.15, 0.1, 0.2, 0.05])


def full_obs(env) -> np.ndarray:
    """MiniGrid's FullyObsWrapper image for an unwrapped env."""
    g = env.grid.encode()
    g[env.agent_pos[0], env.agent_pos[1]] = (C.AGENT, C.RED, env.agent_dir)
    return g


def bfs_path(passable: np.ndarray, start, goal):
    """Cells of a shortest 4-connected path from start to goal (goal need not be passable)."""
    w, h = passable.shape
    prev = {tuple(start): None}
    q = deque([tuple(start)])
    goal = tuple(goal)
    while q:
        cur = q.popleft()
        if cur == goal:
            path = []
            while cur is not None:
                path.append(cur)
                cur = prev[cur]
            return path[::-1]
        for dx, dy in DIRS:
            n = (cur[0] + dx, cur[1] + dy)
            if 0 <= n[0] < w and 0 <= n[1] < h and n not in prev and (passable[n] or n == goal):
                prev[n] = cur
                q.append(n)
    return None


def _find(g, t, color=None):
    m = g[..., 0] == t
    if color is not None:
        m &= g[..., 1] == color
    idx = np.argwhere(m)
    return [tuple(i) for i in idx]


def explorer_action(env, rng, p_random=0.35) -> int:
    """A noisy guided policy: heads for the key, the locked door, the target or the goal, with random
    actions mixed in, so a replay exercises doors, keys, balls and goals."""
    if rng.random() < p_random:
        return int(rng.choice(7, p=RANDOM_P))
    g = env.grid.encode()
    carrying = env.carrying
    locked = _find(g, C.DOOR) and [p for p in _find(g, C.DOOR) if g[p][2] == C.LOCKED]
    target = getattr(env, "obj", None)
    if target is not None and target.type == "goal":  # KeyCorridorGoal: head for the goal square
        target = None
    want, verb = None, "forward"
    if locked and not (carrying is not None and carrying.type == "key"):
        color = g[locked[0]][1]
        keys = _find(g, C.KEY, color)
        if carrying is not None:
            verb = "drop"
        elif keys:
            want, verb = keys[0], "pickup"
    elif locked:
        want, verb = locked[0], "toggle"
    elif target is not None:
        if carrying is not None and carrying is not target:
            verb = "drop"
        elif carrying is None and target.cur_pos is not None:
            want, verb = tuple(target.cur_pos), "pickup"
    else:
        goals = _find(g, C.GOAL)
        want = goals[0] if goals else None
    fx, fy = env.front_pos
    if verb == "drop":
        return C.DROP if g[fx, fy, 0] == C.EMPTY else C.LEFT
    if want is None:
        return int(rng.choice(7, p=RANDOM_P))
    t = g[..., 0]
    passable = (t == C.EMPTY) | (t == C.GOAL) | ((t == C.DOOR) & (g[..., 2] != C.LOCKED))
    path = bfs_path(passable, env.agent_pos, want)
    if path is None or len(path) < 2:
        return int(rng.choice(7, p=RANDOM_P))
    nxt = path[1]
    d = DIRS.index((nxt[0] - env.agent_pos[0], nxt[1] - env.agent_pos[1]))
    if d != env.agent_dir:
        return C.RIGHT if (d - env.agent_dir) % 4 == 1 else C.LEFT
    cell = g[nxt]
    if nxt == want and verb in ("pickup", "toggle"):
        return C.PICKUP if verb == "pickup" else C.TOGGLE
    if cell[0] == C.DOOR and cell[2] == C.CLOSED:
        return C.TOGGLE
    return C.FORWARD


def events(before: np.ndarray, after: np.ndarray, carried_before, carried_after, action, reward, term, trunc):
    """Names of what one minigrid step did (from the full observations and the carried object)."""
    out = []
    db, da = before[..., 0] == C.DOOR, after[..., 0] == C.DOOR
    both = db & da
    sb, sa = before[..., 2], after[..., 2]
    if np.any(both & (sb == C.CLOSED) & (sa == C.OPEN)):
        out.append("door_open")
    if np.any(both & (sb == C.OPEN) & (sa == C.CLOSED)):
        out.append("door_close")
    if np.any(both & (sb == C.LOCKED) & (sa == C.OPEN)):
        out.append("unlock")
    if carried_before is None and carried_after is not None:
        out.append(f"pickup_{carried_after.type}")
    if carried_before is not None and carried_after is None:
        out.append("drop")
    agent_before, agent_after = np.argwhere(before[..., 0] == C.AGENT), np.argwhere(after[..., 0] == C.AGENT)
    if action == C.FORWARD and np.array_equal(agent_before, agent_after):
        out.append("blocked_forward")
    if term and reward > 0:
        out.append("success")
    if trunc:
        out.append("truncated")
    return out


def record_rollout(env, seed: int, steps: int, rng):
    """Reset minigrid with `seed`, act with the explorer; returns (actions, obs, rewards, term, trunc, events)."""
    env.reset(seed=seed)
    acts, obs, rews, terms, truncs, ev = [], [], [], [], [], Counter()
    prev = full_obs(env)
    for _ in range(steps):
        a = explorer_action(env, rng)
        cb = env.carrying
        _, r, te, tr, _ = env.step(a)
        o = full_obs(env)
        ev.update(events(prev, o, cb, env.carrying, a, r, te, tr))
        acts.append(a), obs.append(o), rews.append(r), terms.append(te), truncs.append(tr)
        prev = o
    return (np.array(acts), np.stack(obs), np.array(rews, np.float64), np.array(terms), np.array(truncs), ev)


def layout_stats(obs: np.ndarray, target_type: int = C.GOAL) -> dict:
    """Statistics of one fully observable start layout, computed identically for both implementations."""
    t = obs[..., 0]
    agent = tuple(np.argwhere(t == C.AGENT)[0])
    lab, _ = ndimage.label(t != C.WALL)
    region = lab == lab[agent]
    rooms, n = ndimage.label(region & (t != C.DOOR))
    sizes = ndimage.sum(np.ones_like(rooms), rooms, index=np.arange(1, n + 1))
    doors = t == C.DOOR
    colors = np.bincount(obs[..., 1][doors], minlength=6) if doors.any() else np.zeros(6)
    goal = np.argwhere(t == target_type)
    path = bfs_path(region, agent, tuple(goal[0]))
    stats = {
        "rooms": n,
        "room_size": float(np.mean(sizes)),
        "doors": int(doors.sum()),
        "locked": int((doors & (obs[..., 2] == C.LOCKED)).sum()),
        "path_len": len(path) - 1 if path else -1,
        "dir": int(obs[agent][2]),
        "agent_x": agent[0],
        "agent_y": agent[1],
        "goal_x": int(goal[0][0]),
        "goal_y": int(goal[0][1]),
    }
    for c in range(6):
        stats[f"door_color_{c}"] = int(colors[c])
    return stats
