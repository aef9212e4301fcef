import json
import sys

import pytest

from caster_core.errors import ConfigError, PluginLoadError, UnknownPluginError
from caster_core.executors import LOCAL, LocalExecutorConfig
from caster_core.plugin import Kind, PluginSpec
from caster_core.registry import Registry
from tests.conftest import make_distribution, run_caster

HEAVY = ("torch", "mujoco", "pybullet", "cv2", "diffusers")


def test_discover_lists_builtin_executor():
    entry = Registry.discover().find("local", "executor")
    assert entry.ok and entry.distribution == "caster-core"


def test_unknown_name_suggests_closest():
    registry = Registry.from_specs([LOCAL])
    with pytest.raises(UnknownPluginError) as info:
        registry.get("executor", "locl")
    assert "did you mean 'local'" in info.value.hint
    assert "installed: local" in info.value.hint


def test_name_clash_needs_kind():
    other = PluginSpec(kind=Kind.OPTIMIZER, name="local", factory=lambda c: None)
    registry = Registry.from_specs([LOCAL, other])
    with pytest.raises(UnknownPluginError, match="several plugins"):
        registry.find("local")
    assert registry.find("optimizer/local").kind == Kind.OPTIMIZER


def test_config_error_names_field():
    with pytest.raises(ConfigError, match="max_workers"):
        LOCAL.validate_config({"max_workers": 0})
    assert LOCAL.validate_config({"max_workers": 2}) == LocalExecutorConfig(max_workers=2)


def test_factory_import_error_is_a_plugin_load_error():
    spec = PluginSpec(kind=Kind.OPTIMIZER, name="ghost", factory="no_such_module_here:Thing", install_hint="pip install ghost")
    with pytest.raises(PluginLoadError) as info:
        spec.create()
    assert "ModuleNotFoundError" in info.value.message and info.value.hint == "pip install ghost"


def test_spec_rejects_undescribed_config_fields():
    from caster_core.specs import PluginConfig

    with pytest.raises(TypeError, match="description"):
        class Undocumented(PluginConfig):  # noqa: F841
            steps: int = 3


def test_broken_plugin_is_listed_and_others_keep_working(broken_distribution, tmp_path):
    listed = run_caster("plugins", "list", "--json", extra_path=broken_distribution)
    assert listed.returncode == 0, listed.stderr
    entries = {(e["kind"], e["name"]): e for e in json.loads(listed.stdout)}
    broken = entries[("optimizer", "exploding")]
    assert broken["status"] == "broken"
    assert broken["distribution"] == "caster-broken-demo"
    assert "broken on purpose" in broken["error"]
    assert entries[("executor", "local")]["status"] == "ok"

    checked = run_caster("plugins", "check", "local", extra_path=broken_distribution)
    assert checked.returncode == 0, checked.stdout + checked.stderr

    shown = run_caster("plugins", "show", "exploding", extra_path=broken_distribution)
    assert shown.returncode == 0 and "broken on purpose" in shown.stdout
    assert "Traceback" not in shown.stdout + shown.stderr


def test_listing_imports_no_heavy_library(tmp_path):
    site = make_distribution(
        tmp_path / "site", "caster-light-demo",
        {"caster.optimizers": {"lazy": "caster_light_demo_spec:SPEC"}},
        {
            "caster_light_demo_spec": """
                from caster_core.plugin import Kind, PluginSpec
                SPEC = PluginSpec(kind=Kind.OPTIMIZER, name="lazy", factory="caster_light_demo_impl:Impl")
            """,
            "caster_light_demo_impl": "raise RuntimeError('imported too early')\n",
        },
    )
    code = (
        "import sys; from caster_core.cli.main import main; "
        "code = main(['plugins', 'list', '--json']); "
        f"heavy = [m for m in {HEAVY!r} + ('caster_light_demo_impl',) if m in sys.modules]; "
        "print('HEAVY', heavy)"
    )
    import os
    import subprocess

    env = {**os.environ, "PYTHONPATH": str(site)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60)
    assert "HEAVY []" in out.stdout, out.stdout + out.stderr


@pytest.fixture
def extra_distribution(tmp_path):
    """A distribution 'caster-extra-demo' whose optimizer 'needs_extra' names the extra [heavy],
    which requires a package that is not installed, and whose 'plain' optimizer names none."""
    site = make_distribution(
        tmp_path / "site", "caster-extra-demo",
        {"caster.optimizers": {"needs_extra": "caster_extra_demo:NEEDS [heavy]", "plain": "caster_extra_demo:PLAIN"}},
        {
            "caster_extra_demo": """
                from caster_core.plugin import Kind, PluginSpec
                NEEDS = PluginSpec(kind=Kind.OPTIMIZER, name="needs_extra", factory="caster_extra_demo_missing_pkg:Impl", summary="s")
                PLAIN = PluginSpec(kind=Kind.OPTIMIZER, name="plain", factory="caster_extra_demo_missing_pkg:Impl", summary="s")
            """,
        },
    )
    metadata_file = next(site.glob("*.dist-info")) / "METADATA"
    metadata_file.write_text(
        metadata_file.read_text()
        + "Provides-Extra: heavy\n"
        + 'Requires-Dist: caster-no-such-package-xyz==1.0; extra == "heavy"\n'
        + 'Requires-Dist: pydantic>=2; extra == "heavy"\n'
        + 'Requires-Dist: caster-other-missing-xyz; extra == "other"\n'
    )
    return site


def test_missing_extra_is_listed_as_not_installed_with_pip_command(extra_distribution):
    listed = run_caster("plugins", "list", "--json", "--kind", "optimizer", extra_path=extra_distribution)
    assert listed.returncode == 0, listed.stderr
    entries = {e["name"]: e for e in json.loads(listed.stdout)}
    needs = entries["needs_extra"]
    assert needs["status"] == "not installed"
    assert needs["missing"] == ["caster-no-such-package-xyz"]  # pydantic is installed; the other extra is not asked for
    assert needs["install"] == "pip install 'caster-extra-demo[heavy]'"
    assert entries["plain"]["status"] == "ok" and "missing" not in entries["plain"]

    table = run_caster("plugins", "list", "--kind", "optimizer", extra_path=extra_distribution)
    assert "not installed" in table.stdout and "pip install 'caster-extra-demo[heavy]'" in table.stdout

    named = run_caster("plugins", "check", "needs_extra", extra_path=extra_distribution)
    assert named.returncode == 1 and "NOT INSTALLED" in named.stdout and "caster-extra-demo[heavy]" in named.stdout


def test_create_of_a_not_installed_plugin_names_the_pip_command(extra_distribution, monkeypatch):
    monkeypatch.syspath_prepend(str(extra_distribution))
    registry = Registry.discover()
    entry = registry.find("needs_extra", "optimizer")
    assert entry.ok and not entry.installed and entry.spec is not None  # the config still validates
    with pytest.raises(PluginLoadError) as info:
        registry.create("optimizer", "needs_extra")
    assert "not installed" in info.value.message and "caster-no-such-package-xyz" in info.value.message
    assert info.value.hint == "install them: pip install 'caster-extra-demo[heavy]'"


def test_install_command_uses_the_editable_folder(tmp_path, monkeypatch):
    from importlib import metadata

    from caster_core.registry import install_command

    site = make_distribution(tmp_path / "site", "caster-local-demo", {}, {})
    dist_info = next(site.glob("*.dist-info"))
    source = tmp_path / "work" / "plugins" / "caster-local-demo"
    source.mkdir(parents=True)
    (dist_info / "direct_url.json").write_text(json.dumps({"url": source.as_uri(), "dir_info": {"editable": True}}))
    dist = metadata.Distribution.at(dist_info)
    monkeypatch.chdir(tmp_path / "work")
    assert install_command(dist, ["models"]) == "pip install -e 'plugins/caster-local-demo[models]'"
    monkeypatch.chdir(tmp_path)
    (dist_info / "direct_url.json").write_text(json.dumps({"url": source.as_uri(), "dir_info": {}}))
    assert install_command(dist, ["models"]) == "pip install 'work/plugins/caster-local-demo[models]'"
