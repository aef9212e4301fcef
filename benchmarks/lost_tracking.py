"""Does a tracker know when it has lost the object? Precision and recall of its lost frames.

Videos of the scripted generator with the appearance knobs on: ``vanish`` (the last moved
object is not drawn for ``vanish_duration_s``, 1 s) and ``morph`` (drawn in other colours for
``morph_duration_s``), each with rate 1, and ``clean`` (both 0), on the shipped pipelines'
settings otherwise (profile ``typical``, monocular depth). The ground truth's ``vanish`` /
``morph`` flags are the frames where the object is gone or changed; with ``visibility_truth``
the generator also flags the frames where the hand leaves less than a quarter of it in sight
(``occluded:<object>``). The object is *out of sight* where either holds. The tracker's lost
frames are those of the object's track with visibility false. Over every frame after the
first:

- precision: lost frames that are out of sight / lost frames;
- recall: frames gone or changed (the knob's flags) that are lost / those frames;
- on ``clean`` videos, the share of frames lost while the object is in sight (false alarms),
  and the share of out-of-sight frames (the hand) that are lost.

Usage::

    MUJOCO_GL=egl python benchmarks/lost_tracking.py [--tasks a,b] [--seeds 0-2] [--tracker rigid_flow] [--set key=value]

The last line of stdout is one JSON object of the figures.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import yaml

from caster_core.registry import Registry

CONDITIONS = {"vanish": {"vanish_rate": 1.0}, "morph": {"morph_rate": 1.0}, "clean": {}}


def seeds_of(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default="paper")
    parser.add_argument("--tasks", default="", help="comma-separated (default: every task of the suite but the pours)")
    parser.add_argument("--seeds", default="0-2")
    parser.add_argument("--tracker", default="rigid_flow")
    parser.add_argument("--set", action="append", default=[], help="tracker config key=value (YAML value)")
    args = parser.parse_args()

    registry = Registry.discover()
    suite = registry.create("task_suite", args.suite)
    names = [n for n in args.tasks.split(",") if n] or [n for n in suite.names() if not n.startswith("pour")]
    tracker_config = {k: yaml.safe_load(v) for k, _, v in (item.partition("=") for item in args.set)}
    tracker = registry.create("tracker", args.tracker, tracker_config)
    keys = ("tp", "fp", "found", "gone", "unseen", "unseen_lost", "seen")
    counts = {c: dict.fromkeys(keys, 0) for c in CONDITIONS}
    started = time.perf_counter()
    for name in names:
        task = suite.load(name)
        simulator = registry.create("simulator", "mujoco")
        simulator.load(task.scene)
        observation = simulator.render(task.scene.cameras[0].name)
        row = []
        for condition, knobs in CONDITIONS.items():
            generator = registry.create("video_generator", "scripted",
                                        {"profile": "typical", "depth": "monocular", "visibility_truth": True, **knobs})
            for seed in seeds_of(args.seeds):
                video, truth = generator.generate_with_truth(task, observation, seed, task.clock.num_frames, task.clock.fps)
                events = truth.metadata["events"]
                event = events.get(condition) if condition != "clean" else None
                obj = event["object"] if event else task.handled_objects[0]
                tracks = tracker.track(video, observation, task)
                if obj not in tracks:
                    continue
                lost = ~np.asarray(tracks[obj].visibility, bool)[1:]
                gone = np.zeros_like(lost) if condition == "clean" else np.asarray(truth.error_flags[condition], bool)[1:]
                unseen = gone | np.asarray(truth.error_flags[f"occluded:{obj}"], bool)[1:]
                c = counts[condition]
                c["tp"] += int((lost & unseen).sum())
                c["fp"] += int((lost & ~unseen).sum())
                c["found"] += int((lost & gone).sum())
                c["gone"] += int(gone.sum())
                c["unseen"] += int(unseen.sum())
                c["unseen_lost"] += int((lost & unseen).sum())
                c["seen"] += int((~unseen).sum())
            c = counts[condition]
            row.append(f"{condition}: lost {c['tp'] + c['fp']} ({c['fp']} in sight), gone {c['gone']} ({c['found']} lost)")
        print(f"{name:24s} (running totals) " + "  ".join(row), flush=True)

    figures: dict[str, object] = {"tracker": args.tracker, "config": tracker_config, "tasks": len(names),
                                  "seeds": len(seeds_of(args.seeds))}
    for condition in ("vanish", "morph"):
        c = counts[condition]
        figures[f"{condition}_precision"] = round(c["tp"] / max(c["tp"] + c["fp"], 1), 3)
        figures[f"{condition}_recall"] = round(c["found"] / max(c["gone"], 1), 3)
    both = {k: counts["vanish"][k] + counts["morph"][k] for k in keys}
    figures["precision"] = round(both["tp"] / max(both["tp"] + both["fp"], 1), 3)
    figures["recall"] = round(both["found"] / max(both["gone"], 1), 3)
    clean = counts["clean"]
    figures["clean_false_lost_share"] = round(clean["fp"] / max(clean["seen"], 1), 4)
    figures["clean_out_of_sight_lost_share"] = round(clean["unseen_lost"] / max(clean["unseen"], 1), 3)
    figures["seconds"] = round(time.perf_counter() - started, 1)
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
