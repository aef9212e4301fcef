"""Particles placed where the video shows them (``particles_seen``): the shares on scripted
pour videos, the placement rule, and the colour guard."""

from __future__ import annotations

import numpy as np
import pytest

from caster_core.plugin import Kind
from caster_core.registry import Registry
from caster_core.specs import TaskSpec
from caster_core.tasks import resolve_task
from caster_validators.particles_seen import SeenGroup, place_seen, see_particles
from caster_validators.predicate import PredicateValidator, replay_poses
from caster_validators.specs import PredicateConfig

SIZE = (320, 240)


def _sized(task: TaskSpec) -> TaskSpec:
    cameras = [c.model_copy(update={"width": SIZE[0], "height": SIZE[1]}) for c in task.scene.cameras]
    return task.model_copy(update={"scene": task.scene.model_copy(update={"cameras": tuple(cameras)})})


@pytest.fixture(scope="module")
def pour_videos():
    """pour_cup, scripted (typical, monocular depth): seed 0 pours into the bowl, seed 4 is a
    wrong-goal video (the water ends beside it)."""
    registry = Registry.discover()
    task = _sized(resolve_task("pour_cup", registry))
    twin = registry.create(Kind.SIMULATOR, "mujoco")
    twin.load(task.scene)
    observation = twin.render(task.scene.cameras[0].name)
    generator = registry.create(Kind.VIDEO_GENERATOR, "scripted", {"profile": "typical", "depth": "monocular"})
    videos = {seed: generator.generate_with_truth(task, observation, seed, task.clock.num_frames, task.clock.fps)
              for seed in (0, 4)}
    assert not videos[0][1].wrong_goal and videos[4][1].wrong_goal
    return task, observation, {seed: video for seed, (video, _) in videos.items()}


def _shares(task, observation, video) -> dict[str, float]:
    names, poses = replay_poses(task, {}, video.num_frames, 0.3, np.radians(70.0))
    frames = range(video.num_frames - 5, video.num_frames)
    (seen,) = see_particles(video, task, observation, names, poses, frames)
    return {c: float(np.nanmean(v)) for c, v in seen.shares.items()}


def test_the_water_is_seen_in_the_bowl_only_when_it_was_poured_there(pour_videos) -> None:
    task, observation, videos = pour_videos
    poured, wrong = _shares(task, observation, videos[0]), _shares(task, observation, videos[4])
    assert poured["bowl"] > 0.8, poured
    assert wrong["bowl"] < 0.1, wrong


def test_the_validator_keeps_the_pour_and_rejects_the_wrong_goal(pour_videos) -> None:
    task, observation, videos = pour_videos
    validator = PredicateValidator(PredicateConfig())
    kept = validator.validate(videos[0], task, observation)
    assert kept.passed and any("seen in the last frames" in r for r in kept.reasons), kept.reasons
    assert not validator.validate(videos[4], task, observation).passed


def test_without_depth_the_rule_alone_decides(pour_videos) -> None:
    task, observation, videos = pour_videos
    video = videos[0]
    names, poses = replay_poses(task, {}, video.num_frames, 0.3, np.radians(70.0))
    flat = type(video)(frames=video.frames, fps=video.fps, depth=None)
    assert see_particles(flat, task, observation, names, poses, [video.num_frames - 1]) == []


def test_a_static_object_of_the_water_colour_is_not_taken_for_water(pour_videos) -> None:
    """A band of the water's colour painted over the far table in every frame (a blue mug
    for blue water) does not change where the water is seen."""
    task, observation, videos = pour_videos
    video = videos[4]  # the water ends outside the bowl
    frames = video.frames.copy()
    frames[:, : SIZE[1] // 4] = (np.asarray(task.scene.particles[0].rgba[:3]) * 255).astype(np.uint8)
    painted = type(video)(frames=frames, fps=video.fps, depth=video.depth)
    assert _shares(task, observation, painted) == pytest.approx(_shares(task, observation, video), abs=0.05)


def test_place_seen_fills_containers_by_share_and_puts_the_rest_on_the_table() -> None:
    task = resolve_task("pour_cup", Registry.discover())
    names = list(task.scene.object_names())
    T = 3
    poses = np.repeat(np.array([o.pose for o in task.scene.objects], float)[None], T, axis=0)
    seen = SeenGroup(group="water", frames=(2,), shares={"bowl": np.array([0.5]), "cup": np.array([0.25])},
                     elsewhere_W=np.array([[0.3, -0.2, 0.05]]))
    out = place_seen(task, names, poses, [seen])
    water = [names.index(n) for n in task.scene.particle_names("water")]
    bowl, cup = names.index("bowl"), names.index("cup")
    near_bowl = np.linalg.norm(out[2, water, :2] - out[2, bowl, :2], axis=1) < 1e-6
    near_cup = np.linalg.norm(out[2, water, :2] - out[2, cup, :2], axis=1) < 1e-6
    group = task.scene.particle_group("water")
    on_table = np.all(np.isclose(out[2, water, :3], [0.3, -0.2, task.scene.table.height + group.radius]), axis=1)
    # half of the spheres in the bowl, a quarter in the cup, the rest on the table
    assert (near_bowl.sum(), near_cup.sum(), on_table.sum()) == (group.count // 2, group.count // 4,
                                                                 group.count - group.count // 2 - group.count // 4)
    np.testing.assert_array_equal(out[:2], poses[:2])  # frames not seen are untouched
