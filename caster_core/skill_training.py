"""Learning skills from demonstrations: cut, segment, fit, and the folder that holds them.

:func:`train_skills` cuts every demonstration under a folder into skills (a
TemporalSegmenter), segments each skill's entities in every camera view (a Segmenter), builds
the examples (:mod:`caster_core.skill_data`) and fits a SkillSampler and an EffectModel on them.
It writes to the skills folder:

- ``sampler.bin`` and ``effects.bin``: the fitted models (their plugins' ``save``);
- ``skills.json`` (:data:`SKILLS_FILE`): the plugins and configs, every skill with its example
  count, mean duration and demonstrated start, the entity segmentation's scores against the
  twin's truth (where the demos have it), the effect labels' errors, timings;
- ``checkpoints/``: the models' checkpoints (a second run resumes from them).

:func:`load_skills` reads such a folder back.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from caster_core.demos import demo_folders, load_demo, load_truth
from caster_core.errors import BadInputError
from caster_core.plugin import Kind
from caster_core.skill_data import ExtractionSettings, examples_from_demo
from caster_core.skill_execution import skill_table

__all__ = ["SKILLS_FILE", "load_skills", "train_skills"]

SKILLS_FILE = "skills.json"


def _mask_scores(masks: dict[str, np.ndarray], truth: dict[str, np.ndarray]) -> list[tuple[float, float]]:
    """Per entity with truth pixels: (accuracy = recall of its pixels, IoU)."""
    out = []
    for name, mask in masks.items():
        true = truth.get(name)
        if true is None or not true.any():
            continue
        inter = float((mask & true).sum())
        out.append((inter / float(true.sum()), inter / float((mask | true).sum())))
    return out


def _effect_error(example: Any, segment: Any, truth: Any) -> list[tuple[str, float, float]]:
    """Per moving entity the effect label's error against the twin: (name, cm at the object's
    origin, deg)."""
    from caster_core.geometry import matrix_to_quat, pose_to_matrix, quat_angle
    from caster_core.skills import pose_from_9d

    out = []
    X_WA = pose_to_matrix(example.X_WA)
    end = min(segment.end, truth.object_poses.shape[0]) - 1
    for k, name in enumerate(example.entities):
        if name not in truth.object_names:
            continue
        i = truth.object_names.index(name)
        X0, X1 = pose_to_matrix(truth.object_poses[segment.start, i]), pose_to_matrix(truth.object_poses[end, i])
        true_A = np.linalg.inv(X_WA) @ X1 @ np.linalg.inv(X0) @ X_WA
        est_A = pose_to_matrix(pose_from_9d(example.effects[k]))
        origin = np.linalg.inv(X_WA) @ X0[:, 3]
        cm = 100.0 * float(np.linalg.norm((true_A @ origin)[:3] - (est_A @ origin)[:3]))
        out.append((name, cm, float(np.degrees(quat_angle(matrix_to_quat(true_A[:3, :3]), matrix_to_quat(est_A[:3, :3]))))))
    return out


def train_skills(registry: Any, demos: Path, out: Path, *, temporal_segmenter: str = "contact", segmenter: str = "colour_depth",
                 sampler: str = "dp3_diffusion", effect_model: str = "dp3_diffusion", sampler_config: Mapping[str, Any] | None = None,
                 effect_config: Mapping[str, Any] | None = None, horizon: int = 32, seed: int = 0,
                 echo: Callable[[str], None] = print) -> dict[str, Any]:
    """Learn a sampler and an effect model per skill from the demonstrations under ``demos``
    into ``out`` (module docstring); returns the ``skills.json`` record. ``echo`` gets one
    line of progress per demonstration and per 500 training iterations."""
    folders = demo_folders(demos)
    cutter = registry.create(Kind.TEMPORAL_SEGMENTER, temporal_segmenter)
    masker = registry.create(Kind.SEGMENTER, segmenter)
    sampler_config, effect_config = dict(sampler_config or {}), dict(effect_config or {})
    the_sampler = registry.create(Kind.SKILL_SAMPLER, sampler, sampler_config)
    the_effects = registry.create(Kind.EFFECT_MODEL, effect_model, effect_config)
    settings = ExtractionSettings(horizon=horizon, seed=seed)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    examples, scores, effect_errors, per_demo = [], [], [], []
    for k, folder in enumerate(folders, start=1):
        demo = load_demo(folder)
        segments = cutter.segment(demo, demo.task.object_descriptions())
        data = examples_from_demo(demo, segments, masker, settings, source=str(folder))
        truth = load_truth(folder) if (folder / "truth.json").is_file() else None
        for item in data:
            examples.append(item.example)
            if truth is not None:
                for camera, position in item.positions.items():
                    scores += _mask_scores(item.masks[camera], truth.masks(camera, position))
                effect_errors += _effect_error(item.example, item.segment, truth)
        per_demo.append({"demo": str(folder), "skills": [item.example.skill for item in data]})
        echo(f"[{k}/{len(folders)}] {folder}: {', '.join(d.example.skill for d in data) or 'no skills'}")
    if not examples:
        raise BadInputError(f"{demos}: the temporal segmenter found no skills in {len(folders)} demonstrations",
                            "check the demonstrations' gripper signals, or try another --temporal-segmenter")
    extract_s = time.perf_counter() - start

    def progress(report: Any) -> None:
        if int(report.get("iteration", 0)) % 500 == 0 or report.get("iteration") == report.get("iterations"):
            echo(f"  {report.get('skill')}: {report.get('iteration')}/{report.get('iterations')} loss {float(report.get('loss', float('nan'))):.4f}")

    timings = {"extract_s": round(extract_s, 1)}
    for name, model, file in (("sampler", the_sampler, "sampler.bin"), ("effects", the_effects, "effects.bin")):
        t0 = time.perf_counter()
        echo(f"fitting the {name} on {len(examples)} examples")
        model.fit(examples, seed, out / "checkpoints" / name, progress)
        model.save(out / file)
        timings[f"{name}_fit_s"] = round(time.perf_counter() - t0, 1)
    skills = skill_table(examples)
    record = {
        "format": 1, "demos": [str(f) for f in folders], "horizon": horizon, "seed": seed,
        "plugins": {"temporal_segmenter": temporal_segmenter, "segmenter": segmenter,
                    "sampler": {"name": sampler, "config": sampler_config},
                    "effect_model": {"name": effect_model, "config": effect_config}},
        "skills": skills, "per_demo": per_demo, "timings": timings,
        "segmentation": ({"masks": len(scores), "mAcc": float(np.mean([a for a, _ in scores])),
                          "mIoU": float(np.mean([i for _, i in scores]))} if scores else None),
        "effect_labels": ({"entities": len(effect_errors), "mean_cm": float(np.mean([e[1] for e in effect_errors])),
                           "mean_deg": float(np.mean([e[2] for e in effect_errors]))} if effect_errors else None),
    }
    (out / SKILLS_FILE).write_text(json.dumps(record, indent=1))
    return record


def load_skills(registry: Any, folder: Path) -> tuple[dict[str, Any], Any, Any]:
    """``skills.json`` and the sampler and effect model it names, loaded from ``folder``."""
    path = folder / SKILLS_FILE
    if not path.is_file():
        raise BadInputError(f"{folder}: no {SKILLS_FILE}", "learn skills first: caster skills train DEMOS --out FOLDER")
    record = json.loads(path.read_text())
    plugins = record["plugins"]
    the_sampler = registry.create(Kind.SKILL_SAMPLER, plugins["sampler"]["name"], plugins["sampler"]["config"])
    the_sampler.load(folder / "sampler.bin")
    the_effects = registry.create(Kind.EFFECT_MODEL, plugins["effect_model"]["name"], plugins["effect_model"]["config"])
    the_effects.load(folder / "effects.bin")
    return record, the_sampler, the_effects
