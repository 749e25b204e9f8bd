"""The environment families: each one's tasks, the paper's hyper-parameters
for it and the options its ``envs.make`` takes.

Declared here, apart from the families' packages, so that naming a task or
its defaults imports no physics (the DM Control package loads MJX).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Family:
    """One family of tasks behind the ``envs.core.Env`` contract."""

    description: str  # what the CLI's messages call it
    tasks: dict[str, tuple[str, str]]  # name -> (module, factory attribute)
    # The paper's per-family hyper-parameters (SPEC section 1 table): the
    # trainer's value for each key the user leaves null.
    defaults: dict = field(default_factory=dict)
    # envs.make keyword -> allowed values; another family's task takes none.
    options: dict[str, tuple[str, ...]] = field(default_factory=dict)


FAMILIES: dict[str, Family] = {
    "dmc": Family(
        "DM Control tasks",
        # domain-task -> envs.dmc.<domain>.<factory>
        {f"{domain}-{task}": (f"envs.dmc.{domain}", factory)
         for domain, tasks in (("pendulum", {"swingup": "SwingUp"}),
                               ("walker", {"run": "Run", "walk": "Walk"}),
                               ("cheetah", {"run": "Run"}),
                               ("reacher", {"easy": "Easy", "hard": "Hard"}),
                               ("finger", {"spin": "Spin", "turn-easy": "TurnEasy",
                                           "turn-hard": "TurnHard"}),
                               ("ball_in_cup", {"catch": "Catch"}),
                               ("fish", {"upright": "Upright", "swim": "Swim"}))
         for task, factory in tasks.items()},
        dict(batch_size=128, tau=0.995, replay_ratio=1.0, total_steps=2_000_000, w_target=0.5,
             expl_noise_start=0.1, expl_noise_end=0.1, expl_noise_steps=0,
             # One batched reset per 10 chunks (11 starts per run): cheetah's
             # reset settles for 200 physics steps (BENCHMARKS.md, "Where a
             # chunk's time goes").
             reset_every=10),
        # physics: envs.dmc.base.PHYSICS (MJX) and envs.dmc.native (MuJoCo C);
        # aux_formulation: envs.dmc.base.AUX_FORMULATIONS.
        {"physics": ("faithful", "fast", "mujoco"), "aux_formulation": ("printed", "normalized")},
    ),
    "mobile_robot": Family(
        "mobile-robot env",
        {"mobile-robot": ("envs.mobile_robot.env", "MobileRobot")},
        dict(batch_size=128, tau=0.995, replay_ratio=1.0, total_steps=1_000_000, w_target=0.5,
             expl_noise_start=0.9, expl_noise_end=0.1, expl_noise_steps=250_000,
             # Early episodes end in collisions every few dozen steps, and a
             # reset (map + planner) costs many env steps (docs/mobile_robot.md):
             # 64 fresh starts per chunk, so that starts repeat only when
             # episodes average < 16 steps.
             reset_pool=64),
        # envs.mobile_robot.rewards.FORMULATIONS
        {"reward_formulation": ("outcome_outside", "outcome_in_base")},
    ),
    "maniskill": Family(
        "ManiSkill3 tasks",
        # The paper's "MO" (multi-objective) variants of ManiSkill3's tasks.
        {f"{task}MO-v1": ("envs.maniskill.tasks", task)
         for task in ("PickCube", "PullCube", "PullCubeTool", "LiftPegUpright")},
        dict(batch_size=1024, tau=0.99, replay_ratio=0.5, total_steps=2_000_000, w_target=0.25,
             expl_noise_start=0.1, expl_noise_end=0.1, expl_noise_steps=0),
    ),
    # Probe environments with known values (tests and debugging).
    "probe": Family(
        "probe envs",
        {f"probe-{name}": ("envs.probes", factory)
         for name, factory in (("constant", "ConstantReward"), ("action", "ActionReward"),
                               ("two-step", "TwoStep"), ("nan-reward", "NaNReward"))},
        dict(batch_size=64, tau=0.995, replay_ratio=1.0, total_steps=20_000, w_target=0.5,
             expl_noise_start=0.1, expl_noise_end=0.1, expl_noise_steps=0),
    ),
}
