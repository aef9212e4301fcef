"""``dp3_diffusion``: the numpy parts (farthest point sampling, normalisation, augmentations,
config presets) without torch; with torch, the contracts on tiny configs, resume, the saved
file, errors and the published sizes. Everything that needs torch skips without the extra."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from caster_core.errors import BadInputError, ConfigError
from caster_core.skills import SkillExample, SkillQuery, rotation_from_6d, rotation_to_6d
from caster_core.testing.hidden import caster_without
from caster_core.testing.skill_fixtures import PUSH_KEY, REACH_KEY, apply_effect, skill_examples
from caster_dp3.augment import Augmenter, Item, held_entities, move_entities, move_everything, rot_z, shared_from, visible_mask
from caster_dp3.config import PUBLISHED, DP3Config, model_fingerprint
from caster_dp3.fps import farthest_point_indices, resample_indices
from caster_dp3.normalize import MinMax
from caster_dp3.specs import CHECK_CONFIG, DP3_EFFECT_MODEL, DP3_SKILL_SAMPLER

REPO = Path(__file__).resolve().parents[3]
NEEDS_TORCH = "needs caster-dp3[models]: the full set-up (requirements/full.txt)"


def _torch() -> None:
    pytest.importorskip("torch", reason=NEEDS_TORCH)


def _carry_examples(count: int = 4, horizon: int = 8) -> tuple[SkillExample, ...]:
    """``carry[mug,peg]``: the gripper holds the mug and carries it 20 cm along x, turning 30
    degrees; the mug's effect is the TCP's motion."""
    rng = np.random.default_rng(3)
    examples = []
    for index in range(count):
        mug = rng.normal(0.0, 0.02, size=(60, 3)) + [rng.uniform(-0.2, -0.1), rng.uniform(-0.05, 0.05), 0.1]
        peg = rng.normal(0.0, 0.01, size=(40, 3))
        R0 = np.diag([1.0, -1.0, -1.0])
        p0 = mug.mean(axis=0) + [0.0, 0.0, 0.05]
        R_move = rot_z(np.deg2rad(30.0))
        p1 = np.array([0.05, 0.0, 0.2])
        t_move = p1 - R_move @ p0  # the TCP's motion p -> R p + t takes p0 to p1
        s = np.linspace(0.0, 1.0, horizon)
        actions = np.zeros((horizon, 10))
        actions[:, :3] = p0 + s[:, None] * (p1 - p0)
        actions[:, 3:9] = [rotation_to_6d(rot_z(np.deg2rad(30.0) * v) @ R0) for v in s]
        actions[:, 9] = 1.0
        examples.append(SkillExample(
            skill="carry[mug,peg]", entities=("mug", "peg"), points=np.concatenate([mug, peg]).astype(np.float32),
            point_entity=np.r_[np.zeros(60, int), np.ones(40, int)], X_WA=np.array([0.5, 0, 0, 1, 0, 0, 0.0]),
            start=np.concatenate([p0, rotation_to_6d(R0), [1.0]]), actions=actions,
            effects=np.stack([np.concatenate([t_move, rotation_to_6d(R_move)]), [0, 0, 0, 1, 0, 0, 0, 1, 0]]),
            duration_s=2.0, source=f"carry #{index}",
        ))
    return tuple(examples)


# --- numpy parts ----------------------------------------------------------------------------


def test_farthest_point_sampling_is_deterministic_and_spreads():
    rng = np.random.default_rng(0)
    points = np.concatenate([rng.normal(0, 0.01, size=(500, 3)), rng.normal(1.0, 0.01, size=(5, 3))])
    chosen = farthest_point_indices(points, 8)
    assert np.array_equal(chosen, farthest_point_indices(points, 8))
    assert len(set(chosen.tolist())) == 8
    assert (chosen >= 500).any() and (chosen < 500).any()  # both clusters, though one has 1 % of the points
    shuffled = rng.permutation(len(points))
    again = shuffled[farthest_point_indices(points[shuffled], 8)]
    assert set(again.tolist()) == set(chosen.tolist())  # the choice depends on the points, not their order
    few = resample_indices(points[:3], 7)
    assert few.shape == (7,) and set(few.tolist()) == {0, 1, 2}


def test_min_max_maps_the_training_range_to_plus_minus_one_and_back():
    data = np.random.default_rng(1).uniform(-3, 5, size=(20, 4, 3))
    data[..., 2] = 0.25  # a column that never changes
    stats = MinMax.of(data, row_ndim=1)
    y = stats.normalize(data)
    assert np.allclose(y[..., :2].min(axis=(0, 1)), -1) and np.allclose(y[..., :2].max(axis=(0, 1)), 1)
    assert np.allclose(y[..., 2], 0)
    assert np.allclose(stats.denormalize(y), data)
    assert np.allclose(MinMax.from_state(json.loads(json.dumps(stats.to_state()))).denormalize(y), data)


def _item(example: SkillExample) -> Item:
    return Item(example.points.astype(np.float64), example.point_entity, example.start, example.actions, example.effects)


def test_anchor_move_keeps_actions_and_effects_consistent():
    example = skill_examples(per_skill=1)[1]  # push: the box's effect is a real move
    item = _item(example)
    R, t = rot_z(0.15), np.array([0.03, -0.02, 0.01])
    moved = move_everything(item, R, t)
    assert np.allclose(moved.points, item.points @ R.T + t)
    assert np.allclose(moved.actions[:, :3], item.actions[:, :3] @ R.T + t)
    assert np.allclose(rotation_from_6d(moved.actions[:, 3:9]), R @ rotation_from_6d(item.actions[:, 3:9]))
    assert np.array_equal(moved.actions[:, 9], item.actions[:, 9])
    box = item.points[item.labels == 0]
    # the moved effect takes the moved box where the moved scene has the box at the end
    assert np.allclose(apply_effect(moved.effects[0], box @ R.T + t), apply_effect(item.effects[0], box) @ R.T + t)
    assert np.allclose(moved.effects[1], item.effects[1])  # the table still does not move


def test_moving_object_warp_keeps_where_the_skill_ends():
    example = _carry_examples()[0]
    item = _item(example)
    angle, shift = np.deg2rad(25.0), np.array([0.04, -0.03, 0.02])
    moved = move_entities(item, [0], angle, shift)
    mug = item.labels == 0
    centre = item.points[mug].mean(axis=0)
    T = lambda p: (p - centre) @ rot_z(angle).T + centre + shift  # noqa: E731
    assert np.allclose(moved.points[mug], T(item.points[mug]))
    assert np.array_equal(moved.points[~mug], item.points[~mug])  # the anchor stays
    assert np.allclose(moved.start[:3], T(item.start[:3]))
    assert np.allclose(moved.actions[0, :3], T(item.actions[0, :3]))  # the first row moves with the object
    assert np.allclose(moved.actions[-1], item.actions[-1])  # the last row is where it was
    # the mug still ends where it did: X' (T p) = X p
    assert np.allclose(apply_effect(moved.effects[0], moved.points[mug]), apply_effect(item.effects[0], item.points[mug]))


def test_moving_object_warp_settles_where_the_examples_agree():
    examples = _carry_examples(horizon=8)
    spread_apart = np.stack([e.actions for e in examples])
    spread_apart[:, 5, :3] = spread_apart[0, 5, :3]  # row 5 shared (a grasp, a hang), the others not
    assert shared_from(spread_apart, 0.01) == 5
    assert shared_from(np.repeat(spread_apart[:1], 3, axis=0), 0.01) == 0  # all rows shared
    assert shared_from(spread_apart[:, :5], 0.01) == 4  # none shared: the last row
    item = _item(examples[0])
    moved = move_entities(item, [0], np.deg2rad(20.0), np.array([0.05, 0.0, -0.02]), settle_row=3)
    assert not np.allclose(moved.actions[2], item.actions[2])  # still warped (a third of the move)
    assert np.allclose(moved.actions[3:], item.actions[3:])  # from the settle row on, as demonstrated
    waiting = dataclasses.replace(item, actions=np.concatenate([np.repeat(item.actions[:1], 2, axis=0), item.actions[:-2]]))
    shift = np.array([0.05, 0.0, -0.02])
    moved = move_entities(waiting, [0], 0.0, shift, settle_row=4)  # rows 0-2 wait at the start
    assert np.allclose(moved.actions[:3, :3], waiting.actions[:3, :3] + shift)  # they move in full, with the start
    assert np.allclose(moved.actions[3, :3], waiting.actions[3, :3] + shift / 2)


def test_held_entities_tells_carrying_from_reaching_and_pushing():
    assert held_entities(_carry_examples(), 0.02)
    fixtures = skill_examples(per_skill=3)
    assert not held_entities([e for e in fixtures if e.skill == REACH_KEY], 0.02)
    assert not held_entities([e for e in fixtures if e.skill == PUSH_KEY], 0.02)


def test_pseudo_view_hides_the_far_side():
    rng = np.random.default_rng(2)
    sphere = rng.normal(size=(3000, 3))
    sphere = 0.1 * sphere / np.linalg.norm(sphere, axis=1, keepdims=True)
    seen = visible_mask(sphere, np.random.default_rng(5), (30.0, 30.0), 1.0, 0.01, 0.01)
    assert 0.2 < seen.mean() < 0.7
    assert sphere[seen, 2].mean() > sphere[~seen, 2].mean()  # seen from above: the top half
    again = visible_mask(sphere, np.random.default_rng(5), (30.0, 30.0), 1.0, 0.01, 0.01)
    assert np.array_equal(seen, again)


def test_augmenter_draws_the_same_numbers_whatever_it_applies():
    example = _carry_examples()[0]
    for config in (DP3Config(), DP3Config(anchor_probability=0, moving_probability=0, view_probability=0)):
        rng = np.random.default_rng(0)
        Augmenter(config, 2, moving=True)(_item(example), rng)
        assert rng.bit_generator.state == _after_one_call()


def _after_one_call() -> dict:
    rng = np.random.default_rng(0)
    rng.random(3), rng.uniform(-1, 1, size=2), rng.uniform(-1, 1, size=(2, 3)), rng.random(2), rng.integers(0, 2**63 - 1)
    return rng.bit_generator.state


def test_published_preset_and_overrides():
    published = DP3Config(preset="published")
    assert (published.num_points, published.encoder_dim, published.channels, published.ddim_steps) == (2048, 128, (128, 256, 512), 50)
    assert (published.lr, published.adam_betas, published.weight_decay) == (7e-5, (0.95, 0.999), 1e-6)
    assert (published.beta_min, published.beta_max, published.kernel_size, published.groups) == (1e-4, 0.02, 5, 8)
    assert all(getattr(published, k) == (tuple(v) if isinstance(v, list) else v) for k, v in PUBLISHED.items())
    assert DP3Config(preset="published", ddim_steps=20).ddim_steps == 20
    again = DP3Config.model_validate(json.loads(published.model_dump_json()))
    assert again == published
    cpu = DP3Config()
    assert (cpu.num_points, cpu.channels, cpu.prediction, cpu.iterations, cpu.action_normalization) == (512, (32, 64, 128), "sample", 1000, "step")
    assert (published.prediction, published.action_normalization) == ("epsilon", "column")
    assert model_fingerprint(cpu) == model_fingerprint(DP3Config(device="cpu", num_threads=2, progress_every=7))
    assert model_fingerprint(cpu) != model_fingerprint(DP3Config(lr=2e-3))
    with pytest.raises(ValueError, match="groups 8 must divide"):
        DP3Config(channels=(64, 100))
    with pytest.raises(ValueError, match="odd"):
        DP3Config(kernel_size=4)


def test_listed_as_not_installed_without_torch():
    listed = caster_without({"torch"}, "plugins", "list", "--json", cwd=REPO)
    assert listed.returncode == 0, listed.stderr
    entries = {(e["kind"], e["name"]): e for e in json.loads(listed.stdout)}
    for kind in ("skill_sampler", "effect_model"):
        entry = entries[(kind, "dp3_diffusion")]
        assert entry["status"] == "not installed" and "torch" in entry["missing"]
        assert entry["install"] == "pip install -e 'plugins/caster-dp3[models]'"


# --- with torch -------------------------------------------------------------------------------


# The same suite as `caster plugins check --all`, which CI (.ci/run) runs for every installed plugin: slow here, so
# the default run does not run it twice.
@pytest.mark.slow
@pytest.mark.parametrize("spec", [DP3_SKILL_SAMPLER, DP3_EFFECT_MODEL], ids=lambda s: s.kind.value)
def test_contracts(spec):
    _torch()
    from caster_core.testing import check_plugin

    report = check_plugin(spec)
    assert report.passed, [f"{r.check}: {r.message}" for r in report.failed]


TINY = {**CHECK_CONFIG, "iterations": 40, "checkpoint_every": 10, "progress_every": 10}


class Stop(Exception):
    pass


def _weights(model, key):
    return model._trained[key].weights


def test_resume_ends_with_the_weights_of_an_uninterrupted_fit(tmp_path):
    _torch()
    import torch

    examples = _carry_examples()
    key = examples[0].skill
    whole = DP3_SKILL_SAMPLER.create(TINY)
    seen: list[dict] = []
    whole.fit(examples, 3, tmp_path / "whole", progress=seen.append)
    assert [p["iteration"] for p in seen] == [10, 20, 30, 40]
    assert all(p["skill"] == key and p["iterations"] == 40 and np.isfinite(p["loss"]) and p["elapsed_s"] >= 0 for p in seen)

    def stop_at_20(report):
        if report["iteration"] == 20:
            raise Stop

    broken = DP3_SKILL_SAMPLER.create(TINY)
    with pytest.raises(Stop):
        broken.fit(examples, 3, tmp_path / "resumed", progress=stop_at_20)
    resumed = DP3_SKILL_SAMPLER.create(TINY)
    seen = []
    resumed.fit(examples, 3, tmp_path / "resumed", progress=seen.append)
    assert [p["iteration"] for p in seen] == [30, 40]  # it went on from the checkpoint at 20
    a, b = _weights(whole, key), _weights(resumed, key)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)

    again = DP3_SKILL_SAMPLER.create(TINY)
    seen = []
    again.fit(examples, 3, tmp_path / "whole", progress=seen.append)  # finished: nothing to train
    assert [p["iteration"] for p in seen] == [40]
    query = SkillQuery.of(examples[1])
    assert np.array_equal(again.sample(query, 4, 0), whole.sample(query, 4, 0))

    other_seed = DP3_SKILL_SAMPLER.create(TINY)
    seen = []
    other_seed.fit(examples, 4, tmp_path / "whole", progress=seen.append)  # another seed does not resume
    assert [p["iteration"] for p in seen] == [10, 20, 30, 40]
    assert not all(torch.equal(a[k], _weights(other_seed, key)[k]) for k in a)


def test_samples_are_valid_rows_and_queries_are_resampled(tmp_path):
    _torch()
    examples = _carry_examples()
    config = {**TINY, "anchor_probability": 1.0, "moving_probability": 1.0, "view_probability": 0.5, "normalization_draws": 2,
              "pool_factor": 2.0, "ema_max_decay": 0.99}
    sampler = DP3_SKILL_SAMPLER.create(config)
    sampler.fit(examples, 0, tmp_path)
    assert sampler._trained["carry[mug,peg]"].moving  # auto: the mug is held
    example = examples[0]
    few = SkillQuery(example.skill, example.points[:20], example.point_entity[:20], example.start)  # fewer than num_points
    out = sampler.sample(few, 5, 1)
    assert out.shape == (5, example.horizon, 10) and out.dtype == np.float64
    R = rotation_from_6d(out[..., 3:9])
    assert np.allclose(np.einsum("...ji,...jk->...ik", R, R), np.eye(3), atol=1e-9)
    assert np.allclose(out[..., 3:9], rotation_to_6d(R))
    assert ((out[..., 9] >= 0) & (out[..., 9] <= 1)).all()
    # every carry example begins at its start row, so samples begin at the query's start
    assert sampler._trained["carry[mug,peg]"].first_row_is_start
    moved = np.concatenate([example.start[:3] + [0.03, -0.02, 0.01], example.start[3:]])
    pinned = sampler.sample(SkillQuery(example.skill, example.points, example.point_entity, moved), 4, 1)
    np.testing.assert_allclose(pinned[:, 0], np.broadcast_to(moved, (4, 10)), atol=1e-6)
    sampler.save(tmp_path / "sampler.bin")
    loose = DP3_SKILL_SAMPLER.create({**config, "inpaint_start": False})  # a sampling setting: the file loads
    loose.load(tmp_path / "sampler.bin")
    free = loose.sample(SkillQuery(example.skill, example.points, example.point_entity, moved), 4, 1)
    assert np.abs(free[:, 0, :3] - moved[:3]).max() > 1e-3
    effects = DP3_EFFECT_MODEL.create(config)
    effects.fit(examples, 0, tmp_path / "effects")
    predicted = effects.predict(SkillQuery.of(example), 3, 2)
    assert predicted.shape == (3, 2, 9) and np.isfinite(predicted).all()


def test_step_normalization_returns_rows_every_example_shares(tmp_path):
    _torch()
    examples = _carry_examples()  # every carry ends at the same pose in the anchor frame
    query = SkillQuery.of(examples[0])
    for mode, shape in (("column", (10,)), ("step", (examples[0].horizon, 10))):
        sampler = DP3_SKILL_SAMPLER.create({**TINY, "action_normalization": mode})
        sampler.fit(examples, 0, tmp_path / mode)
        assert sampler._trained[query.skill].row_stats.low.shape == shape
    out = sampler.sample(query, 4, 1)
    # within the statistics' least half-range (0.1 mm) of the shared last row, however briefly trained
    assert np.abs(out[:, -1, :9] - examples[0].actions[-1, :9]).max() <= 1e-4 + 1e-9
    np.testing.assert_allclose(out[:, 0], np.broadcast_to(query.start, (4, 10)), atol=1e-6)  # the start, from row 0's statistics


def test_rows_every_example_moves_alike_from_its_start_are_kept(tmp_path):
    _torch()
    from caster_dp3.training import SkillData, start_moves

    examples = []
    for example in _carry_examples(horizon=10):  # each: wait two rows, lift 3 then 6 cm, then carry on
        actions = example.actions.copy()
        actions[2:, :] = example.actions[:-2]
        actions[:2] = example.start
        actions[2:4, :9] = example.start[:9]
        actions[2:4, 2] += [0.03, 0.06]
        actions[:, 9] = np.r_[0.5, np.ones(9)]
        examples.append(dataclasses.replace(example, actions=actions, start=np.r_[example.start[:9], 0.5]))
    moves = start_moves(SkillData.of(examples, "actions", 64, 0.02))
    np.testing.assert_allclose(np.array(moves)[:, :3], [[0, 0, 0], [0, 0, 0], [0, 0, 0.03], [0, 0, 0.06]], atol=1e-12)
    assert len(start_moves(SkillData.of(examples[:1], "actions", 64, 0.02))) == 1  # one example agrees with itself everywhere
    sampler = DP3_SKILL_SAMPLER.create(TINY)
    sampler.fit(examples, 0, tmp_path)
    start = examples[0].start.copy()
    start[:3] += [0.2, -0.1, 0.05]  # far outside where the examples start
    out = sampler.sample(SkillQuery(examples[0].skill, examples[0].points, examples[0].point_entity, start), 3, 0)
    np.testing.assert_allclose(out[:, :4, :3], np.broadcast_to(start[:3] + np.array(moves)[:, :3], (3, 4, 3)), atol=1e-9)
    np.testing.assert_allclose(out[:, :4, 3:9], np.broadcast_to(start[3:9], (3, 4, 6)), atol=1e-9)
    assert not np.allclose(out[:, 4, :3], start[:3] + [0.0, 0.0, 0.06], atol=1e-3)  # what follows is the model's


def test_bad_input_is_named(tmp_path):
    _torch()
    examples = _carry_examples()
    sampler = DP3_SKILL_SAMPLER.create(TINY)
    with pytest.raises(BadInputError, match="no examples"):
        sampler.fit((), 0, tmp_path)
    odd = dataclasses.replace(examples[0], actions=examples[0].actions[:5], source="short one")
    with pytest.raises(BadInputError, match="short one has 5 action rows"):
        sampler.fit((examples[0], odd), 0, tmp_path)
    with pytest.raises(BadInputError, match=r"no actions model for skill 'carry\[mug,peg\]'") as info:
        sampler.sample(SkillQuery.of(examples[0]), 2, 0)
    assert "none (fit or load first)" in info.value.hint
    sampler.fit(examples, 0, tmp_path)
    bad_labels = SkillQuery(examples[0].skill, examples[0].points, np.full(len(examples[0].points), 2), examples[0].start)
    with pytest.raises(BadInputError, match="has 2 entities"):
        sampler.sample(bad_labels, 2, 0)


def test_saved_file_round_trips_and_refuses_another_config(tmp_path):
    _torch()
    examples = _carry_examples()
    sampler = DP3_SKILL_SAMPLER.create(TINY)
    sampler.fit(examples, 0, tmp_path / "fit")
    path = tmp_path / "models" / "carry.dp3"
    sampler.save(path)
    query = SkillQuery.of(examples[2])
    same = DP3_SKILL_SAMPLER.create(TINY)
    same.load(path)
    assert same.skills() == ("carry[mug,peg]",)
    assert np.array_equal(same.sample(query, 3, 9), sampler.sample(query, 3, 9))
    runtime_only = DP3_SKILL_SAMPLER.create({**TINY, "num_threads": 2, "progress_every": 3})
    runtime_only.load(path)  # fields that only change how it runs may differ (threads: the last bits)
    np.testing.assert_allclose(runtime_only.sample(query, 3, 9), sampler.sample(query, 3, 9), atol=1e-5)
    other = DP3_SKILL_SAMPLER.create({**TINY, "num_points": 32})
    with pytest.raises(ConfigError, match="different config.*num_points: file 64, this 32"):
        other.load(path)
    with pytest.raises(BadInputError, match="holds a skill_sampler, not a effect_model"):
        DP3_EFFECT_MODEL.create(TINY).load(path)
    with pytest.raises(BadInputError, match="no saved skill_sampler"):
        sampler.load(tmp_path / "missing.dp3")
    (tmp_path / "junk.dp3").write_text("not a model")
    with pytest.raises(BadInputError, match="is not a saved dp3_diffusion model"):
        sampler.load(tmp_path / "junk.dp3")


def test_published_sizes_build_and_run():
    _torch()
    import torch

    from caster_dp3.network import build_net

    config = DP3Config(preset="published")
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        net = build_net(config, "actions", 2, 32, 10)
        effects = build_net(config, "effects", 2, 2, 9)
    assert net.encoder.head[0].out_features == 128
    assert [m.out_channels for m in net.denoiser.modules() if isinstance(m, torch.nn.Conv1d) and m.kernel_size == (5,)][:2] == [128, 128]
    with torch.no_grad():
        cond = net.condition(torch.zeros(2, 2048, 3), torch.zeros(2, 2048, dtype=torch.long), torch.zeros(2, 10))
        assert net(torch.zeros(2, 32, 10), torch.tensor([0, 999]), cond).shape == (2, 32, 10)
        assert net(torch.zeros(2, 30, 10), torch.tensor([0, 999]), cond).shape == (2, 30, 10)  # padded inside
        assert effects(torch.zeros(2, 2, 9), torch.tensor([0, 999]), effects.condition(
            torch.zeros(2, 64, 3), torch.zeros(2, 64, dtype=torch.long), torch.zeros(2, 10))).shape == (2, 2, 9)


def test_device_auto_is_cpu_without_cuda():
    _torch()
    import torch

    sampler = DP3_SKILL_SAMPLER.create({**TINY, "device": "auto"})
    assert sampler.device == ("cuda" if torch.cuda.is_available() else "cpu")
