"""Success per randomisation option: the scripted picker, and the shipped policy under ``standard``.

Each option of the ``standard`` level (``dqnlib.envs.pick.levels``) alone at the level's value,
then all of them at once, on the vector observation (the looks, lighting, colours, texture and
camera jitter, reach only images, so they are left out here), with the scripted picker over
fresh starts per start mode. Then the shipped policy (``dqnlib/policies/files/vector.*``) on
the same fresh starts as its card's, without randomisation and under ``standard``, loaded past
its card check (which refuses ``standard``: it was not trained under it) to measure how far it
falls there.

    python -m benchmarks.pick_success [--episodes 50]

Writes ``benchmarks/results/pick_success.csv`` (setting, policy, start_mode, success,
episodes) and a ``.json`` beside it with the machine record.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
from pathlib import Path

from benchmarks.machine import machine_record
from benchmarks.pick_ship import fresh_success

RESULTS = Path(__file__).resolve().parent / "results"


def settings() -> dict[str, dict]:
    """PickEnv keyword arguments per setting: none, each option of ``standard``, all of it."""
    from dqnlib.envs.pick import ObjectSpec
    from dqnlib.envs.pick.levels import STANDARD, standard_objects

    ranged = standard_objects(ObjectSpec())
    nominal = ObjectSpec()
    out: dict[str, dict] = {"none": {}}
    for field in ("shapes", "mass_range", "half_size_range", "friction_range", "yaw_range"):
        value = getattr(ranged, field)
        out[field] = {"objects": dataclasses.replace(nominal, **{field: value})}
    out["sensor_noise"] = {"randomisation": {"sensor_noise": STANDARD.sensor_noise}}
    out["latency"] = {"randomisation": {"latency": STANDARD.latency}}
    out["standard"] = {"randomisation": "standard"}
    return out


def scripted(env, episodes: int) -> dict[str, float]:
    """The scripted picker's success per start mode on the shipped policy's fresh starts."""
    from dqnlib.envs.pick import ScriptedPicker

    return fresh_success(ScriptedPicker.for_env(env), episodes, env)


def shipped(env, episodes: int) -> dict[str, float]:
    """The shipped vector policy's success per start mode, past its card check."""
    from dqnlib.model_io import load_model
    from dqnlib.policies.shipped import POLICY_DIR, PolicyCard, ShippedPolicy

    card = PolicyCard(**json.loads((POLICY_DIR / "vector.json").read_text(encoding="utf-8")))
    network, _ = load_model(POLICY_DIR / "vector.pt")
    return fresh_success(ShippedPolicy(network, card), episodes, env)


def main(argv: list[str] | None = None) -> None:
    """Measure every setting and write the results."""
    from dqnlib.envs.pick import PickEnv

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=50, help="fresh starts per mode")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")

    rows = []
    runs = [(name, "scripted", kwargs) for name, kwargs in settings().items()]
    runs += [("none", "shipped", {}), ("standard", "shipped", {"randomisation": "standard"})]
    for name, policy, kwargs in runs:
        env = PickEnv(**kwargs)
        success = (scripted if policy == "scripted" else shipped)(env, args.episodes)
        for mode, rate in success.items():
            rows.append({"setting": name, "policy": policy, "start_mode": mode,
                         "success": rate, "episodes": args.episodes})  # fmt: skip
        print(name, policy, success, flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "pick_success.csv", "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    record = {"machine": machine_record(), "episodes": args.episodes}
    (args.out / "pick_success.json").write_text(json.dumps(record, indent=1) + "\n")


if __name__ == "__main__":
    main()
