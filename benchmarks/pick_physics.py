"""The picking arm's physics facts: motion, joint speeds and torques, contacts, scripted success.

Measures what a robotics user checks before trusting a simulation for sim-to-real, sampling
every physics substep (through MuJoCo's control callback):

- motion: tool speed along a commanded straight move (mean, min and max once moving) and the
  peak tool acceleration, at the default 0.25 m/s and at 0.75 m/s;
- random actions: the largest joint speed (deg/s) and actuator torque (N m) per joint;
- grasp: how far a held box slips in the gripper during fast moves, and whether it drops;
- contacts: finger pads into a box squeezed face-on and edge-on, a box into the table
  (resting, during scripted picks, tilted on an edge), a closed gripper pressed into the table
  (depth, force, and how many of those steps the task calls stuck);
- the scripted picker's success per start mode with the default and randomised objects.

    python -m benchmarks.pick_physics --tag after
    PYTHONPATH=/path/to/old/checkout python -m benchmarks.pick_physics --tag before

    python -m benchmarks.pick_physics --compare before after   # pick_physics.md

Writes ``benchmarks/results/pick_physics_<tag>.csv`` (key, metric, value, unit) and a
``.json`` beside it with the machine record and the MuJoCo version. Runs on the env's public
API (and the action names), so an older checkout can be measured with the same script.
"""

from __future__ import annotations

import argparse
import csv
import inspect
import json
import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from benchmarks.machine import machine_record

RESULTS = Path(__file__).resolve().parent / "results"
RANDOMISED = {"half_size_range": (0.01, 0.017), "mass_range": (0.1, 2.0),
              "friction_range": (0.5, 1.5)}  # fmt: skip


def _pick():
    from dqnlib.envs import pick  # imports MuJoCo

    return pick


@contextmanager
def every_substep(fn: Callable) -> Iterator[None]:
    """Call ``fn(model, data)`` at every physics substep (MuJoCo's control callback)."""
    mujoco = _pick().env.mujoco
    mujoco.set_mjcb_control(lambda m, d: fn(m, d))
    try:
        yield
    finally:
        mujoco.set_mjcb_control(None)


def _tool_velocity(env) -> np.ndarray:
    mujoco = _pick().env.mujoco
    out = np.zeros(6)
    site = env.model.site("tool").id
    mujoco.mj_objectVelocity(env.model, env.data, mujoco.mjtObj.mjOBJ_SITE, site, out, 0)
    return out[3:].copy()


def _action(name: str) -> int:
    return _pick().ACTION_NAMES.index(name)


def motion(step_size: float, distance: float = 0.3) -> dict[str, float]:
    """Tool speed and acceleration along a straight ``distance`` move in +y from the above
    start, 10 cm over a box at (0.45, -0.15): well inside the arm's reach."""
    pick = _pick()
    spec = pick.ObjectSpec(x_range=(0.45, 0.45), y_range=(-0.15, -0.15))
    env = pick.PickEnv(objects=spec, step_size=step_size)
    env.reset(seed=0, options={"start_mode": "above"})
    for _ in range(10):
        env.step(_action("stay"))
    moves = round(distance / step_size)
    velocities = []
    with every_substep(lambda m, d: velocities.append(_tool_velocity(env))):
        for _ in range(moves):
            env.step(_action("+y"))
        for _ in range(10):
            env.step(_action("stay"))
    v = np.array(velocities)
    speed = np.linalg.norm(v, axis=1)
    substeps = env.physics.substeps
    moving = speed[4 * substeps : moves * substeps]  # after 4 steps of getting up to speed
    accel = np.linalg.norm(np.diff(v, axis=0), axis=1) / env.physics.timestep
    commanded = step_size / (substeps * env.physics.timestep)
    env.close()
    return {
        "commanded_speed": commanded,
        "speed_mean": float(moving.mean()),
        "speed_min": float(moving.min()),
        "speed_max": float(moving.max()),
        "accel_peak": float(accel.max()),
    }


def random_actions(episodes: int = 12, steps: int = 200) -> dict[str, np.ndarray]:
    """Largest joint speed (deg/s) and actuator torque (N m) per joint under random actions."""
    pick = _pick()
    env = pick.PickEnv()
    rng = np.random.default_rng(0)
    dofs = env.controller._vadr
    speed, torque = np.zeros(6), np.zeros(6)

    def sample(m, d):
        np.maximum(speed, np.abs(d.qvel[dofs]), out=speed)
        np.maximum(torque, np.abs(d.qfrc_actuator[dofs]), out=torque)

    with every_substep(sample):
        for episode in range(episodes):
            env.reset(seed=episode, options={"start_mode": pick.START_MODES[episode % 3]})
            for _ in range(steps):
                env.step(int(rng.integers(env.action_space.n)))
    env.close()
    return {"joint_speed_max": np.degrees(speed), "joint_torque_max": torque}


def _close_until_held(env, limit: int = 25) -> bool:
    for _ in range(limit):
        obs, *_ = env.step(_action("close"))
        contacts = obs[_pick().OBS_LAYOUT["finger_contacts"]]
        if contacts.min() > 0.5:
            for _ in range(5):  # let the squeeze settle
                env.step(_action("close"))
            return True
    return False


def slip(mass: float, step_size: float = 0.03, swings: int = 3) -> dict[str, float]:
    """How far a held box moves relative to the tool while the arm swings at speed."""
    pick = _pick()
    env = pick.PickEnv(
        objects=pick.ObjectSpec(
            mass=mass, yaw_range=(0.0, 0.0), x_range=(0.45, 0.45), y_range=(0.0, 0.0)
        ),
        step_size=0.01,
    )
    env.reset(seed=0, options={"start_mode": "in_grasp"})
    held = _close_until_held(env)
    for _ in range(6):
        env.step(_action("+z"))
    env.step_size = step_size
    relative = env.objects.position(env.data) - env.controller.tool_position(env.data)
    start = relative.copy()
    worst = 0.0
    dropped = False
    for _ in range(swings):
        for name in ("+x", "-x", "+y", "-y"):
            for _ in range(4):
                _, _, _, _, info = env.step(_action(name))
                relative = env.objects.position(env.data) - env.controller.tool_position(env.data)
                worst = max(worst, float(np.linalg.norm(relative - start)))
                dropped |= not info["lifted"]
    env.close()
    return {"held": float(held), "slip_mm": 1000 * worst, "dropped": float(dropped)}


def _penetrations(env, first: str, second: str | None) -> list[float]:
    """Depths (m) of the current contacts between geoms named ``first`` and ``second``
    (``second=None``: ``first`` against anything)."""
    m, d = env.model, env.data
    a = m.geom(first).id
    b = None if second is None else m.geom(second).id
    out = []
    for contact in d.contact[: d.ncon]:
        g1, g2 = contact.geom
        if a in (g1, g2) and (b is None or b in (g1, g2)):
            out.append(max(-float(contact.dist), 0.0))
    return out


def pad_penetration(yaw: float, settle: int = 25) -> float:
    """Deepest pad-into-box penetration (mm) with the box squeezed at ``yaw`` (0: face-on)."""
    pick = _pick()
    env = pick.PickEnv(objects=pick.ObjectSpec(yaw_range=(yaw, yaw)))
    env.reset(seed=0, options={"start_mode": "in_grasp"})
    depths: list[float] = []
    for step in range(settle):
        env.step(_action("close"))
        if step >= settle - 10:
            for pad in ("pad_left", "pad_right"):
                depths += _penetrations(env, pad, "object")
    env.close()
    return 1000 * max(depths, default=0.0)


def table_penetration_scripted(episodes: int = 20) -> np.ndarray:
    """Box-into-table depths (m) at every substep of scripted picks (all start modes)."""
    pick = _pick()
    env = pick.PickEnv()
    policy = pick.ScriptedPicker.for_env(env)
    depths: list[float] = []
    with every_substep(lambda m, d: depths.extend(_penetrations(env, "object", "table"))):
        for episode in range(episodes):
            obs, _ = env.reset(seed=episode, options={"start_mode": pick.START_MODES[episode % 3]})
            done = False
            while not done:
                obs, _, terminated, truncated, _ = env.step(policy(obs))
                done = terminated or truncated
    env.close()
    return np.array(depths)


def table_penetration_tilted(settle: int = 25) -> float:
    """Deepest box-into-table depth (mm) for a box put down resting on one edge."""
    pick = _pick()
    env = pick.PickEnv()
    env.reset(seed=0, options={"start_mode": "far"})
    half = env.objects.half_size(env.model)
    quat = env.objects.quaternion(env.data)
    quat[:] = (math.cos(math.pi / 8), math.sin(math.pi / 8), 0.0, 0.0)  # 45 deg about x
    env.objects.position(env.data)[2] = half * math.sqrt(2.0)
    _pick().env.mujoco.mj_forward(env.model, env.data)
    depths: list[float] = []
    with every_substep(lambda m, d: depths.extend(_penetrations(env, "object", "table"))):
        for _ in range(settle):
            env.step(_action("stay"))
    env.close()
    return 1000 * max(depths, default=0.0)


def _table_force(env) -> float:
    """Normal force (N) of every contact with the table beyond the box's weight, after a
    step (contact forces are only consistent with the contact list once a step is done)."""
    mujoco = _pick().env.mujoco
    m, d = env.model, env.data
    table = m.geom("table").id
    force = np.zeros(6)
    total = 0.0
    for i, contact in enumerate(d.contact[: d.ncon]):
        if table in contact.geom:
            mujoco.mj_contactForce(m, d, i, force)
            total += abs(float(force[0]))
    return total - float(m.body_mass[m.body("object").id]) * 9.81


def press_into_table(presses: int = 14) -> dict[str, float]:
    """Press the closed gripper, holding the box, down into the table ``presses`` steps:
    the deepest contact with the table (at any substep), the force on the table beyond the
    box's weight (largest after any step, and the mean of the last 5) and the steps the task
    calls stuck."""
    pick = _pick()
    env = pick.PickEnv()
    env.reset(seed=0, options={"start_mode": "in_grasp"})
    _close_until_held(env)
    table = env.model.geom("table").id
    deepest = 0.0

    def sample(m, d):
        nonlocal deepest
        for contact in d.contact[: d.ncon]:
            if table in contact.geom:
                deepest = max(deepest, -float(contact.dist))

    stuck = 0
    forces = []
    with every_substep(sample):
        for _ in range(presses):
            _, _, _, _, info = env.step(_action("-z"))
            stuck += bool(info["stuck"])
            forces.append(_table_force(env))
    env.close()
    return {"depth_mm": 1000 * deepest, "force_peak_n": max(forces),
            "force_steady_n": float(np.mean(forces[-5:])), "stuck_steps": stuck,
            "steps": presses}  # fmt: skip


def scripted_success(objects: dict, episodes: int) -> dict[str, float]:
    """The scripted picker's success rate per start mode, and the MuJoCo warnings."""
    pick = _pick()
    env = pick.PickEnv(objects=pick.ObjectSpec(**objects))
    policy = pick.ScriptedPicker.for_env(env)
    out = {}
    warned = 0
    for index, mode in enumerate(pick.START_MODES):
        wins = 0
        for episode in range(episodes):
            obs, _ = env.reset(seed=10_000 * index + episode, options={"start_mode": mode})
            done = False
            while not done:
                obs, _, terminated, truncated, info = env.step(policy(obs))
                done = terminated or truncated
            wins += bool(info["is_success"])
            warned += sum(int(w.number) for w in env.data.warning) > 0
        out[mode] = wins / episodes
    out["episodes_with_warnings"] = warned
    env.close()
    return out


def measure(episodes: int) -> list[tuple[str, float, str]]:
    """Every fact as (metric, value, unit)."""
    rows: list[tuple[str, float, str]] = []
    for step_size in (0.01, 0.03):
        facts = motion(step_size)
        label = f"move {facts['commanded_speed']:.2f} m/s"
        rows += [(f"{label}: tool speed mean", facts["speed_mean"], "m/s"),
                 (f"{label}: tool speed min", facts["speed_min"], "m/s"),
                 (f"{label}: tool speed max", facts["speed_max"], "m/s"),
                 (f"{label}: peak tool acceleration", facts["accel_peak"], "m/s^2")]  # fmt: skip
    joints = random_actions()
    for j in range(6):
        rows.append((f"random actions: J{j + 1} speed max", joints["joint_speed_max"][j], "deg/s"))
    for j in range(6):
        rows.append((f"random actions: J{j + 1} torque max", joints["joint_torque_max"][j], "N m"))
    for mass in (0.1, 0.5):
        facts = slip(mass)
        rows += [
            (f"0.75 m/s swings, {mass} kg box: slip", facts["slip_mm"], "mm"),
            (f"0.75 m/s swings, {mass} kg box: dropped", facts["dropped"], "0/1"),
        ]
    rows.append(("pad into box, face-on squeeze", pad_penetration(0.0), "mm"))
    rows.append(("pad into box, edge-on squeeze (45 deg)", pad_penetration(math.pi / 4), "mm"))
    depths = 1000 * table_penetration_scripted()
    for q in (50, 99):
        rows.append((f"box into table, scripted picks: p{q}", float(np.percentile(depths, q)),
                     "mm"))  # fmt: skip
    rows.append(("box into table, scripted picks: max", float(depths.max()), "mm"))
    rows.append(("box into table, resting on an edge: max", table_penetration_tilted(), "mm"))
    press = press_into_table()
    rows += [("closed gripper pressed down: depth into table", press["depth_mm"], "mm"),
             ("closed gripper pressed down: peak force on table", press["force_peak_n"], "N"),
             ("closed gripper pressed down: steady force on table", press["force_steady_n"], "N"),
             (f"closed gripper pressed down: stuck steps of {press['steps']}",
              press["stuck_steps"], "steps")]  # fmt: skip
    shapes = [("default cube", {}), ("randomised size, mass, friction", RANDOMISED)]
    if "shapes" in inspect.signature(_pick().ObjectSpec).parameters:  # Picking II's shapes
        shapes += [(f"randomised {shape}", {**RANDOMISED, "shapes": (shape,)})
                   for shape in ("long_box", "cylinder", "hex_prism", "hex_bar")]  # fmt: skip
    for name, objects in shapes:
        success = scripted_success(objects, episodes)
        for mode in _pick().START_MODES:
            rows.append((f"scripted success, {name}: {mode}", 100 * success[mode], "%"))
        rows.append((f"scripted, {name}: episodes with MuJoCo warnings",
                     success["episodes_with_warnings"], "episodes"))  # fmt: skip
    return rows


def key(metric: str) -> str:
    """A metric's short name for doc markers: its words in lower case, joined by ``_``."""
    return "_".join("".join(c if c.isalnum() else " " for c in metric.lower()).split())


def compare(before: str, after: str) -> Path:
    """Write ``pick_physics.md``: the two tags' figures side by side, one row per metric."""

    def read(tag: str) -> dict[str, tuple[str, str]]:
        with open(RESULTS / f"pick_physics_{tag}.csv", newline="", encoding="utf-8") as src:
            return {row["metric"]: (row["value"], row["unit"]) for row in csv.DictReader(src)}

    old, new = read(before), read(after)
    lines = ["# MuJoCo picking: the physics facts, before and after Picking II", "",
             f"`python -m benchmarks.pick_physics --tag {after}` on this checkout; "
             f"`{before}`: the same script on the checkout before the changes.", "",
             f"| metric | {before} | {after} | unit |", "|---|---|---|---|"]  # fmt: skip
    for metric, (value, unit) in new.items():
        lines.append(f"| {metric} | {old.get(metric, ('-',))[0]} | {value} | {unit} |")
    path = RESULTS / "pick_physics.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def main(argv: list[str] | None = None) -> None:
    """Measure and write ``pick_physics_<tag>.csv`` and ``.json`` (or, with ``--compare``,
    the table of two tags)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tag", default="quick")
    parser.add_argument("--episodes", type=int, default=50, help="scripted episodes per mode")
    parser.add_argument("--compare", nargs=2, metavar=("BEFORE", "AFTER"),
                        help="write pick_physics.md from two tags' results")  # fmt: skip
    args = parser.parse_args(argv)
    if args.compare:
        print(compare(*args.compare))
        return
    rows = measure(args.episodes)
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"pick_physics_{args.tag}.csv"
    with open(path, "w", newline="", encoding="utf-8") as out:
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(("key", "metric", "value", "unit"))
        writer.writerows((key(name), name, f"{value:.4g}", unit) for name, value, unit in rows)
    record = machine_record()
    record["mujoco"] = _pick().env.mujoco.__version__
    import dqnlib

    record["dqnlib_path"] = str(Path(dqnlib.__file__).parent)
    path.with_suffix(".json").write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    for name, value, unit in rows:
        print(f"{name:60s} {value:10.4g} {unit}")


if __name__ == "__main__":
    main()
