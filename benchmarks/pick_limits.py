"""The picking arm's command layer, contacts and timing, before and after issue 37's changes.

Measured on the env's public API, so an older checkout can be measured with the same script:

- contacts: the sliding friction MuJoCo gives the object's contacts with a pad and with the
  table at object friction 0.2; a 1 kg cube's scripted in-grasp success at friction 0.05
  and 1.0 (the grasp holding or slipping);
- a far command (0.38 m from the home start, sent 40 times): peak tool speed and acceleration;
- the joints' peak actual speeds (deg/s) over scripted picks at 1, 2 and 5 cm steps;
- the scripted picker under one step of observation latency, per start mode;
- the share of the default workspace box the arm cannot reach with the tool pointing down
  (inverse kinematics on a 9x9x9 grid), and, after, the share the reach check admits;
- the grasp at rest: the deepest pad-into-object contact (mm) and how far a held cube
  (0.1, 1 and 2 kg) creeps relative to the tool in 4 s;
- after: a real-time simulated robot's period and jitter over 50 periods.

    python -m benchmarks.pick_limits --tag after
    PYTHONPATH=/path/to/old/checkout python benchmarks/pick_limits.py --tag before

Writes ``benchmarks/results/pick_limits_<tag>.json``.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
FAR = (0.5, 0.2, 0.05)


def _substep_sampler(env, out: list) -> None:
    from dqnlib.envs.pick.env import mujoco

    site = env.model.site("tool").id

    def sample(m, d):
        velocity = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, site, velocity, 0)
        out.append((velocity[3:].copy(), np.abs(env.controller.joint_velocities(d)).copy()))

    mujoco.set_mjcb_control(sample)


def _stop_sampling() -> None:
    from dqnlib.envs.pick.env import mujoco

    mujoco.set_mjcb_control(None)


def _episodes(env, mode: str, episodes: int, seed: int = 0) -> float:
    from dqnlib.envs.pick import ScriptedPicker

    picker, wins = ScriptedPicker.for_env(env), 0
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode, options={"start_mode": mode})
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(picker(obs))
            done = terminated or truncated
        wins += bool(info["is_success"])
    return wins / episodes


def contacts(episodes: int) -> dict:
    """Contact frictions at object friction 0.2; a 1 kg cube held at friction 0.05 and 1.0."""
    from dqnlib.envs.pick import ACTION_NAMES, ObjectSpec, PickEnv

    env = PickEnv(objects=ObjectSpec(friction=0.2))
    env.reset(seed=0, options={"start_mode": "in_grasp"})
    for _ in range(10):
        env.step(ACTION_NAMES.index("close"))
    obj, table = env.model.geom("object").id, env.model.geom("table").id
    pads = {env.model.geom(p).id for p in ("pad_left", "pad_right")}
    found = {"pad": [], "table": []}
    for c in env.data.contact[: env.data.ncon]:
        if obj in c.geom:
            other = int(c.geom[0] if c.geom[1] == obj else c.geom[1])
            key = "pad" if other in pads else "table" if other == table else None
            if key:
                found[key].append(float(c.friction[0]))
    out = {f"{k}_friction_at_object_0_2": max(v) for k, v in found.items() if v}
    for friction in (0.05, 1.0):
        held = PickEnv(objects=ObjectSpec(mass=1.0, friction=friction))
        out[f"held_1kg_at_friction_{friction:g}"] = _episodes(held, "in_grasp", episodes)
    return out


def far_command() -> dict:
    """Peak tool speed (m/s) and acceleration (m/s^2) following one far command."""
    from dqnlib.envs.pick import PickEnv
    from dqnlib.envs.pick.commands import CartesianCommand

    env, samples = PickEnv(), []
    env.reset(seed=0, options={"start_mode": "far"})
    _substep_sampler(env, samples)
    try:
        for _ in range(40):
            env.send(CartesianCommand(FAR))
    finally:
        _stop_sampling()
    v = np.array([s[0] for s in samples])
    accel = np.linalg.norm(np.diff(v, axis=0), axis=1) / env.physics.timestep
    return {"far_tool_speed_peak": float(np.linalg.norm(v, axis=1).max()),
            "far_tool_accel_peak": float(accel.max())}  # fmt: skip


def joint_speeds(episodes: int) -> dict:
    """Peak actual joint speeds (deg/s) over scripted picks, every mode, per step size."""
    from dqnlib.envs.pick import START_MODES, PickEnv

    out = {}
    for step in (0.01, 0.02, 0.05):
        env, samples = PickEnv(step_size=step), []
        _substep_sampler(env, samples)
        try:
            for mode in START_MODES:
                _episodes(env, mode, episodes)
        finally:
            _stop_sampling()
        peaks = np.degrees(np.max([s[1] for s in samples], axis=0))
        limits = np.asarray(env.robot_spec.joint_speed_limits)
        for joint in range(6):
            out[f"step_{step:g}_j{joint + 1}_peak_deg_s"] = float(peaks[joint])
        out[f"step_{step:g}_peak_over_limit"] = float((peaks / limits).max())
    return out


def latency(episodes: int) -> dict:
    """Scripted success per start mode under one step of observation latency."""
    from dqnlib.envs.pick import START_MODES, PickEnv

    env = PickEnv(randomisation={"latency": 1})
    return {f"latency_1_{mode}": _episodes(env, mode, episodes, 1000) for mode in START_MODES}


def workspace() -> dict:
    """Share of the workspace box out of tool-down reach (IK), and what the reach admits."""
    from dqnlib.envs.pick import PickEnv
    from dqnlib.envs.pick.controller import IK_SEED

    env = PickEnv()
    limits = env.command_limits
    grid = [np.linspace(a, b, 9) for a, b in zip(limits.low, limits.high, strict=True)]
    unreachable = admitted = 0
    for point in itertools.product(*grid):
        env.controller.solve(point, IK_SEED, 200)
        unreachable += env.controller.residual > 1e-3
        reach = getattr(env, "reach", None)
        admitted += reach is None or reach.contains(np.array(point))
    return {"box_unreachable": unreachable / 9**3, "box_admitted": admitted / 9**3}


def grasp() -> dict:
    """Pad sink (mm, deepest contact) and creep (mm in 4 s at rest) of a lifted cube."""
    from benchmarks.pick_physics import _action, _close_until_held, _penetrations
    from dqnlib.envs.pick import ObjectSpec, PickEnv

    out = {}
    for mass in (0.1, 1.0, 2.0):
        spec = ObjectSpec(mass=mass, yaw_range=(0.0, 0.0), x_range=(0.45, 0.45),
                          y_range=(0.0, 0.0))  # fmt: skip
        env = PickEnv(objects=spec)
        env.reset(seed=0, options={"start_mode": "in_grasp"})
        _close_until_held(env)
        for name in ("+z",) * 6 + ("stay",) * 5:
            env.step(_action(name))
        start = env.objects.position(env.data) - env.controller.tool_position(env.data)
        sink = 0.0
        for _ in range(100):  # 4 s
            env.step(_action("stay"))
            for pad in ("pad_left", "pad_right"):
                sink = max([sink, *_penetrations(env, pad, "object")])
        end = env.objects.position(env.data) - env.controller.tool_position(env.data)
        out[f"grasp_{mass:g}kg_sink_mm"] = 1000 * sink
        out[f"grasp_{mass:g}kg_creep_mm"] = 1000 * float(np.linalg.norm(end - start))
    return out


def real_time(periods: int = 50) -> dict:
    """A real-time simulated robot's mean period and jitter (ms)."""
    try:
        from dqnlib.envs.pick.sim_robot import SimulatedRobot
    except ImportError:
        return {}
    from dqnlib.envs.pick import PickEnv
    from dqnlib.envs.pick.commands import CartesianCommand

    robot = SimulatedRobot(PickEnv(), real_time=True)
    robot.reset(seed=0, start_mode="far")
    for _ in range(periods):
        robot.send(CartesianCommand(FAR))
    jitter = robot.jitter()
    return {f"real_time_period_{k}_ms": 1000 * jitter[k] for k in ("mean", "std", "worst")}


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tag", required=True)
    parser.add_argument("--episodes", type=int, default=10, help="per start mode and setting")
    args = parser.parse_args(argv)
    import mujoco

    facts = {"mujoco": mujoco.__version__, "episodes": args.episodes}
    for part in (contacts, latency, joint_speeds):
        facts.update(part(args.episodes))
    facts.update(far_command())
    facts.update(workspace())
    facts.update(grasp())
    facts.update(real_time())
    path = RESULTS / f"pick_limits_{args.tag}.json"
    path.write_text(json.dumps(facts, indent=1, sort_keys=True) + "\n")
    print(json.dumps(facts, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
