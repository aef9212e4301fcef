"""Hook plugins: extra CLI commands through the caster.hooks entry-point group."""

from tests.conftest import make_distribution, run_caster


def test_hook_plugin_adds_a_cli_command_and_a_broken_one_is_skipped(tmp_path):
    site = make_distribution(
        tmp_path / "site", "caster-hello",
        {"caster.hooks": {"hello": "caster_hello", "broken": "caster_hello_broken"}},
        {
            "caster_hello": """
                import typer
                from caster_core.hooks import hookimpl

                @hookimpl
                def caster_cli_commands(app):
                    @app.command("hello")
                    def hello(name: str = "world") -> None:
                        typer.echo(f"hello {name}")
            """,
            "caster_hello_broken": "raise ImportError('missing dependency')\n",
        },
    )
    result = run_caster("hello", "--name", "twin", extra_path=site)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "hello twin"
    assert run_caster("version", extra_path=site).returncode == 0
    assert "hook plugin skipped" in result.stderr and "missing dependency" in result.stderr
