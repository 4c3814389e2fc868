"""``dynmtf``: the command-line tool. Commands live in one module each and load lazily."""

from __future__ import annotations

import importlib

import click

# command name -> "module:attribute"
COMMANDS = {
    "mtf": "dynmtf.cli.mtf_cmd:mtf",
    "restore": "dynmtf.cli.restore_cmd:restore",
    "psf": "dynmtf.cli.psf_cmd:psf",
    "simulate": "dynmtf.cli.simulate_cmd:simulate",
    "evaluate": "dynmtf.cli.evaluate_cmd:evaluate",
    "bench": "dynmtf.cli.bench_cmd:bench",
}


class LazyGroup(click.Group):
    """A group whose subcommands are imported only when used (fast ``--help``)."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        target = COMMANDS.get(cmd_name)
        if target is None:
            return None
        module, attr = target.split(":")
        return getattr(importlib.import_module(module), attr)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="dynmtf")
def main() -> None:
    """Exact dynamic MTF of image motion, and restoration of motion-blurred frames.

    \b
    Examples:
      dynmtf mtf                       # the paper's scene: CSV + PNG in ./dynmtf-mtf
      dynmtf mtf --scene scene.toml -o out/
      dynmtf mtf --exposure 0.5 --velocity 12 --vibration 8,1 --format json

    Exit codes: 0 ok, 1 some inputs failed, 2 usage error.
    """


if __name__ == "__main__":
    main()
