"""The ``ray`` Executor on a local cluster: its contract, a worker killed mid-item, and
``caster bench --executor ray`` against the local executor on two tiny tasks."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

from caster_core.bench import run_bench
from caster_core.errors import BadInputError
from caster_core.pipeline.rundir import read_json
from caster_core.registry import Registry
from caster_core.testing import parametrize_with_contracts
from caster_core.testing.bench_results import comparable, trajectory_bytes
from caster_core.testing.fixtures import tiny_pipeline_spec
from caster_ray.specs import RAY

ray = pytest.importorskip("ray")
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import this test module

TITLE = b"ray::caster_item"


def running_items() -> list[int]:
    """Pids of the Ray workers running an item now."""
    pids = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and (entry / "cmdline").read_bytes().startswith(TITLE):
                pids.append(int(entry.name))
        except OSError:
            continue
    return pids


def kill_when(condition: Any, timeout_s: float = 120.0) -> list[int]:
    """SIGKILL, from a thread, the one worker running an item as soon as ``condition()``
    holds; the list returned receives its pid."""
    killed: list[int] = []

    def watch() -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if condition():
                pids = running_items()
                if len(pids) == 1:
                    os.kill(pids[0], signal.SIGKILL)
                    killed.append(pids[0])
                    return
            time.sleep(0.05)
    threading.Thread(target=watch, daemon=True).start()
    return killed


def logged_square(args: tuple[Path, int]) -> int:
    """Record each start of the item in ``folder``; the first start of item 2 waits to be killed."""
    folder, item = args
    with (folder / f"starts_{item}").open("a") as f:
        f.write(f"{os.getpid()}\n")
    if item == 2 and len((folder / "starts_2").read_text().split()) == 1:
        (folder / "item_2_waiting").write_text("")
        time.sleep(120)
    return item * item


@pytest.mark.skipif(not Path("/proc/self/cmdline").exists(), reason="finds the worker through /proc")
def test_a_killed_worker_is_retried_and_finished_items_are_kept(tmp_path: Path) -> None:
    executor = Registry.discover().create("executor", "ray", {"max_workers": 1})
    killed = kill_when(lambda: (tmp_path / "item_2_waiting").exists())
    assert executor.map(logged_square, [(tmp_path, i) for i in range(4)]) == [0, 1, 4, 9]
    assert len(killed) == 1
    starts = {i: (tmp_path / f"starts_{i}").read_text().split() for i in range(4)}
    assert [len(starts[i]) for i in range(4)] == [1, 1, 2, 1]  # only the killed item ran again
    assert starts[2][0] != starts[2][1]  # in a new worker process


@pytest.mark.slow  # `caster plugins check --all` runs it in CI
@parametrize_with_contracts(RAY)
def test_ray_contract(contract) -> None:  # noqa: ANN001 - the check runner
    contract()


def test_an_unreachable_cluster_is_a_one_line_error() -> None:
    executor = Registry.discover().create("executor", "ray", {"address": "127.0.0.1:1"})
    with pytest.raises(BadInputError, match="cannot reach the cluster"):
        executor.map(abs, [1])


# --- the bench -------------------------------------------------------------------------------

TASKS = ("tiny_block_in_bowl", "plate_orange")


def write_pipelines(folder: Path) -> Path:
    """Two methods that share videos and tracks: the replay of the reference and a seeded cem."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, optimizer in (("retarget", {"plugin": "replay"}), ("caster", None)):
        (folder / f"{name}.yaml").write_text(yaml.safe_dump(tiny_pipeline_spec(name, optimizer, task="banana_in_pan")))
    return folder


@pytest.fixture(scope="module")
def fake_plugins() -> Any:
    """Workers find the fakes as any process would: through CASTER_PLUGINS."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CASTER_PLUGINS", "caster_core.testing.fakes:fake_specs")
        registry = Registry.discover()
        for kind, name in (("simulator", "mujoco"), ("optimizer", "cem"), ("optimizer", "replay")):
            if name not in registry.names(kind):
                pytest.skip(f"needs the {kind} plugin '{name}'")
        yield registry


def test_bench_on_ray_equals_local_with_a_worker_killed_mid_task(tmp_path: Path, fake_plugins: Registry) -> None:
    pipelines = write_pipelines(tmp_path / "pipelines")
    local = run_bench(("retarget", "caster"), TASKS, tmp_path / "local", registry=fake_plugins, pipelines_dir=pipelines)
    assert all(c.status == "finished" for c in local.cells.values())
    second_task_started = tmp_path / "on_ray" / TASKS[1] / "caster"
    killed = kill_when(second_task_started.exists)
    on_ray = run_bench(("retarget", "caster"), TASKS, tmp_path / "on_ray", registry=fake_plugins, pipelines_dir=pipelines,
                       jobs=1, executor="ray")
    assert len(killed) == 1  # the worker was killed while the second task's second method ran
    assert on_ray.cell(TASKS[1], "retarget").status == "read back"  # finished before the kill: not run again
    assert all(on_ray.cell(t, "caster").status == "finished" for t in TASKS)
    assert comparable(read_json(tmp_path / "on_ray" / "results.json")) == comparable(read_json(tmp_path / "local" / "results.json"))
    assert trajectory_bytes(tmp_path / "on_ray") == trajectory_bytes(tmp_path / "local") != {}
    assert read_json(tmp_path / "on_ray" / "results.json")["pieces"][0]["executor"] == "ray"
    for task in TASKS:  # the second method reused the first one's videos and tracks
        stages = read_json(tmp_path / "on_ray" / task / "caster" / "manifest.json")["stages"]
        assert all(stages[s]["computed"] == 0 for s in ("video_generator", "validator", "tracker"))
