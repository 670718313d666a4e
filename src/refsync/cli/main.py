"""The ``refsync`` command: a thin layer over the Python API.

Errors: bad input prints one line ``refsync: error: ...`` and exits 2; a failure at run time
prints one line and exits 1; ``--debug`` (before the command name) shows the traceback.
"""
from __future__ import annotations

import importlib
import sys

import click

from ..errors import InputError, RefsyncError

# Each command lives in its own module refsync.cli.<module> as a click command named ``command``.
COMMANDS = [
    ("orbit", "orbit"),
    ("basin", "basin"),
    ("simulate", "simulate"),
    ("bench", "bench"),
    ("prevalence", "prevalence"),
    ("costs", "costs"),
    ("reproduce", "reproduce"),
    ("sweep", "sweep"),
    ("sweep-plot", "sweep_plot"),
    ("check-config", "check_config"),
    ("design", "design"),
]


class LazyGroup(click.Group):
    """Imports a command's module only when that command runs (keeps ``--help`` fast)."""

    def list_commands(self, ctx):
        return [name for name, module in COMMANDS if _module_exists(module)]

    def get_command(self, ctx, name):
        for cmd_name, module in COMMANDS:
            if cmd_name == name and _module_exists(module):
                return importlib.import_module(f"refsync.cli.{module}").command
        return None


def _module_exists(module: str) -> bool:
    return importlib.util.find_spec(f"refsync.cli.{module}") is not None


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--debug", is_flag=True, help="Show tracebacks on errors.")
@click.version_option(package_name="refsync")
@click.pass_context
def cli(ctx, debug):
    """refsync: stochastic analysis of synchronization in supermarket refrigeration systems."""
    ctx.ensure_object(dict)
    ctx.obj["debug"] = debug


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in argv
    try:
        cli.main(args=argv, prog_name="refsync", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("refsync: aborted", err=True)
        sys.exit(130)
    except click.exceptions.NoSuchOption as exc:
        _fail(f"{exc.format_message()}", 2, debug)
    except click.exceptions.UsageError as exc:
        msg = exc.format_message().replace("\n", " ")
        if exc.ctx is not None and exc.ctx.command is not None and exc.ctx.info_name:
            msg = f"{exc.ctx.info_name}: {msg}"
        _fail(msg, 2, debug)
    except click.exceptions.ClickException as exc:
        _fail(exc.format_message().replace("\n", " "), exc.exit_code or 1, debug)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except InputError as exc:
        _fail(str(exc), 2, debug)
    except RefsyncError as exc:
        _fail(str(exc), 1, debug)
    except KeyboardInterrupt:
        click.echo("refsync: interrupted", err=True)
        sys.exit(130)
    except BrokenPipeError:
        sys.exit(1)
    except Exception as exc:  # a bug: still one line unless --debug
        _fail(f"internal error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)",
              1, debug)
    return 0


def _fail(message: str, code: int, debug: bool):
    if debug:
        import traceback
        traceback.print_exc()
    click.echo(f"refsync: error: {message}", err=True)
    sys.exit(code)


if __name__ == "__main__":
    main()
