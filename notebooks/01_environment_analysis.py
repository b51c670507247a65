# %% [markdown]
# # 01 · The virtual environment (paper Section 2, Figures 1-3, Table 7)
#
# The paper trains its agents in minigrid's **MiniGrid-Empty-8x8-v0** and **-16x16-v0**: an empty
# room, a green goal in the bottom-right corner, a sparse reward. This notebook regenerates, from the
# kit's code on top of the real `minigrid` package:
#
# * Figure 1: both environments rendered;
# * Figure 2: one state as RGB image, as minigrid's two-character string form and as the 3-channel matrix;
# * Figure 3: the flattening of the matrix (outer wall removed) to 108 / 588 values, with the index of
#   every (cell, channel);
# * the three actions, the reward as a function of steps (equation 1);
# * Table 7's last column: start states per curriculum level, computed by the region code;
# * the histogram of optimal (breadth-first search) path lengths over all start states: the physical
#   limit that the trained agents are compared against in notebook 03.
#
# Traps this kit handles for you (minigrid 3.2): `MiniGrid-Empty-16x16-v0` always starts at (1, 1), so
# random starts need `agent_start_pos=None`; `max_steps=50` (the paper's) must be passed explicitly; the
# observation grid is indexed `[x][y]`; the agent's direction sits in its cell's third channel.

# %% tags=["parameters"]
results_dir: str = ""         # where figures, tables and metrics go (empty: the git-ignored results/scratch/; relative: from the repo root)
example_state: list[int] = [3, 2, 1]  # (x, y, dir) of the 8x8 state shown in Figures 2-3
tile_size: int = 32  # pixels per cell in the rendered images (minigrid's default)
seed: int = 0  # seed of the random action sequences used in the twin check

# %%
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from hsp_lib.kit.record import Recorder
from hsp_lib.rl import curriculum
from hsp_lib.rl import gridworld as gw
from hsp_lib.rl.fastgrid import BatchedGrid

rec = Recorder("01_environment_analysis", results_dir)
example = gw.check_start(8, example_state)

# %% [markdown]
# ## Figure 1: the two environments
# Rendered by minigrid itself, the agent (red triangle) at a start state drawn uniformly from all of them.

# %%
fig, axes = plt.subplots(1, 2, figsize=(9, 4.5))
for ax, size in zip(axes, gw.SIZES):
    env = gw.HSPEmptyEnv(size=size, render_mode="rgb_array", highlight=False, tile_size=tile_size)
    env.reset(seed=seed)
    ax.imshow(env.render())
    ax.set_title(f"{gw.ENV_IDS[size]}  (minigrid Empty {size}x{size})")
    ax.axis("off")
rec.figure(fig, "fig01_environments")

# %% [markdown]
# ## Figure 2: one state, three ways
# minigrid's string form writes each cell as two characters (object, colour; the agent as its heading
# arrow). The matrix holds `(object, colour, state)` per cell, indexed `[x][y]`; the agent's cell holds
# `(10 agent, 0 red, direction)`.

# %%
env = gw.HSPEmptyEnv(size=8, render_mode="rgb_array", highlight=False, tile_size=tile_size)
obs, _ = env.reset(options={"start_state": example})
full = env.grid.encode()
full[env.agent_pos[0]][env.agent_pos[1]] = (10, 0, env.agent_dir)
text = env.pprint_grid()
print(text)

fig, axes = plt.subplots(1, 5, figsize=(17, 3.6), gridspec_kw={"width_ratios": [1, 1.1, 1, 1, 1]})
axes[0].imshow(env.render()); axes[0].set_title("RGB image"); axes[0].axis("off")
axes[1].text(0.02, 0.5, text, family="monospace", fontsize=10, va="center"); axes[1].set_title("string form"); axes[1].axis("off")
for c, (ax, name) in enumerate(zip(axes[2:], ["object", "colour", "state (direction)"])):
    ax.imshow(full[:, :, c].T, cmap="viridis")
    for x in range(8):
        for y in range(8):
            ax.text(x, y, int(full[x, y, c]), ha="center", va="center", color="w", fontsize=8)
    ax.set_title(f"channel {c}: {name}"); ax.set_xlabel("x"); ax.set_ylabel("y")
rec.figure(fig, "fig02_state_three_ways")

# %% [markdown]
# ## Figure 3: flattening
# The outer wall never changes, so it is removed and the remaining `(size-2) x (size-2) x 3` values
# are flattened in minigrid's `[x][y][channel]` order: index `((x-1)*(size-2) + (y-1))*3 + channel`.

# %%
rows = []
for size in gw.SIZES:
    for x in range(1, size - 1):
        for y in range(1, size - 1):
            for c, cname in enumerate(["object", "colour", "state"]):
                rows.append({"size": size, "index": gw.obs_index(size, x, y, c), "x": x, "y": y, "channel": cname})
index_table = pd.DataFrame(rows).sort_values(["size", "index"])
rec.table(index_table[index_table["size"] == 8], "fig03_flat_index_8x8")
rec.table(index_table[index_table["size"] == 16], "fig03_flat_index_16x16")
assert (index_table.groupby("size")["index"].agg(lambda s: sorted(s) == list(range(len(s))))).all()

fig, ax = plt.subplots(figsize=(14, 1.6))
ax.imshow(obs[None, :], aspect="auto", cmap="viridis")
ax.set_yticks([])
ax.set_xticks(range(0, len(obs), 6))
ax.set_title(f"flat observation of the state above: {len(obs)} values (agent cell at index {gw.obs_index(8, *example[:2], 0)})")
rec.figure(fig, "fig03_flattening")
rec.metric("obs_size", {str(s): gw.obs_size(s) for s in gw.SIZES})
rec.metric("example_agent_triplet", obs[gw.obs_index(8, *example[:2], 0):][:3])

# %% [markdown]
# ## The three actions and the reward
# 0 turns left, 1 turns right, 2 moves forward (a move into the wall leaves the agent in place).
# Reaching the goal after `n` steps pays `1 - 0.9 n / 50`; a timeout at 50 steps pays 0.

# %%
fig, axes = plt.subplots(1, 4, figsize=(13, 3.4))
env.reset(options={"start_state": example})
axes[0].imshow(env.render()); axes[0].set_title(f"start {example}"); axes[0].axis("off")
action_results = {}
for ax, a in zip(axes[1:], range(3)):
    env.reset(options={"start_state": example})
    env.step(a)
    action_results[gw.ACTIONS[a]] = env.state
    ax.imshow(env.render()); ax.set_title(f"action {a}: {gw.ACTIONS[a]} -> {env.state}"); ax.axis("off")
rec.figure(fig, "actions")
rec.metric("action_results", action_results)

steps = np.arange(1, 51)
fig, ax = plt.subplots(figsize=(6, 3.5))
ax.plot(steps, gw.success_reward(steps), marker=".")
ax.set_xlabel("steps to reach the goal"); ax.set_ylabel("reward"); ax.set_title("equation 1: R = 1 - 0.9 steps / 50")
ax.grid(alpha=0.3)
rec.figure(fig, "reward_vs_steps")
rec.metric("reward_at_1_and_50_steps", [float(gw.success_reward(1)), float(gw.success_reward(50))])

# %% [markdown]
# ## Table 7: start states per curriculum level
# Counted by the region code (square regions anchored at the goal corner, each cell times four directions,
# the goal excluded), not typed in. For 8x8 the paper shows three stages without sizes; the kit's choice is
# explained in `hsp_lib/rl/curriculum.py`.

# %%
for size in (16, 8):
    t = pd.DataFrame(curriculum.level_table(size))
    rec.table(t, f"table7_levels_{size}x{size}")
    print(f"{size}x{size}\n", t.to_string(index=False))
counts16 = [r["start_states"] for r in curriculum.level_table(16)]
rec.metric("table7_start_states_16", counts16)
rec.metric("table7_start_states_8", [r["start_states"] for r in curriculum.level_table(8)])
rec.metric("n_start_states", {str(s): int(len(gw.start_states(s))) for s in gw.SIZES})
assert counts16 == [32, 96, 192, 320, 480, 672, 780]

fig, axes = plt.subplots(1, 7, figsize=(17, 2.8))
for ax, lv, n in zip(axes, curriculum.PAPER_SCHEDULES[16], counts16):
    m = curriculum.region_mask(16, lv.side).astype(float)
    m[14, 14] = 2
    ax.imshow(m, cmap="Greens", vmin=0, vmax=2); ax.set_title(f"{lv.side}x{lv.side}: {n} states"); ax.axis("off")
rec.figure(fig, "table7_regions_16x16")

# %% [markdown]
# ## Optimal path lengths (breadth-first search over cell x direction)

# %%
fig, axes = plt.subplots(1, 2, figsize=(11, 3.5))
summary = []
for ax, size in zip(axes, gw.SIZES):
    d = gw.optimal_steps(size)
    ax.hist(d, bins=np.arange(d.min(), d.max() + 2) - 0.5, rwidth=0.85)
    ax.set_title(f"{size}x{size}: {len(d)} start states, mean {d.mean():.2f} steps")
    ax.set_xlabel("shortest number of actions to the goal"); ax.set_ylabel("start states")
    summary.append({"size": size, "start_states": len(d), "min": int(d.min()), "mean": round(float(d.mean()), 3), "max": int(d.max()),
                    "mean_optimal_reward": round(float(gw.success_reward(d).mean()), 4)})
rec.figure(fig, "optimal_path_lengths")
summary = pd.DataFrame(summary)
rec.table(summary, "optimal_path_lengths")
rec.metric("optimal", summary.set_index("size").to_dict(orient="index"))

# %% [markdown]
# ## The numpy twin agrees with minigrid
# The fast batched twin (used for evaluation and training) is checked against minigrid here on every start
# state for one random action sequence each (the test suite checks transitions, rewards and flags too).

# %%
rng = np.random.default_rng(seed)
agree = {}
for size in gw.SIZES:
    starts = gw.start_states(size)
    acts = rng.integers(0, 3, size=(len(starts), 60))
    twin = BatchedGrid(size, len(starts))
    twin_obs = [twin.reset(starts)]
    for t in range(acts.shape[1]):
        twin_obs.append(twin.step(acts[:, t])[0])
    ok = 0
    for i, s in enumerate(starts):
        e = gw.HSPEmptyEnv(size=size)
        e.reset(options={"start_state": s})
        same = np.array_equal(gw.minigrid_full_obs(e), twin_obs[0][i])
        for t, a in enumerate(acts[i]):
            _, _, term, trunc, _ = e.step(int(a))
            same &= np.array_equal(gw.minigrid_full_obs(e), twin_obs[t + 1][i])
            if term or trunc:
                break
        ok += bool(same)
    agree[str(size)] = ok
print(agree)
rec.metric("twin_agrees_on_starts", agree)
assert agree == {"8": 140, "16": 780}

# %%
rec.save()
