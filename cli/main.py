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
    "measure": "dynmtf.cli.measure_cmd:measure",
    "estimate": "dynmtf.cli.estimate_cmd:estimate",
    "bench": "dynmtf.cli.bench_cmd:bench",
}


# command name -> its one-line help, for ``dynmtf --help`` without importing the commands
SHORT_HELP = {
    "bench": "Speed against error of the exact OTF and of the restorations",
    "estimate": "The motion estimated blind from each of FRAMES (no scene file, no edges)",
    "evaluate": "Quality of restored frames: PSNR, SSIM, ISNR against references",
    "measure": "The MTF measured from straight edges in FRAMES (ISO 12233 slanted-edge method)",
    "mtf": "MTF and PTF curves of a scene, with the paper's baselines, and a PNG plot.",
    "psf": "Export the motion blur kernel of a scene for other tools.",
    "restore": "Restore motion-blurred frames: files, folders and glob patterns.",
    "simulate": "Blur SHARP by a scene's motion, as a camera would, and write OUTPUT.",
}


class LazyGroup(click.Group):
    """A group whose subcommands are imported only when used (fast ``--help``: the list of
    commands comes from :data:`SHORT_HELP`, not from the command modules)."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, SHORT_HELP.get(name, "")) for name in self.list_commands(ctx)]
        with formatter.section("Commands"):
            formatter.write_dl(rows)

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
